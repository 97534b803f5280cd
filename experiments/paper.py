"""The paper's Tables 1, 3, 4 and 5 on generated rooms, through the public ``jpseg`` commands only.

    python experiments/paper.py table3 --budget cpu               # fill Table 3 (resumable)
    python experiments/paper.py all --budget full --dry-run       # every row, a few steps, exits 0
    python experiments/paper.py table1 --rows deeplab --seeds 3

Steps: ``jpseg synth`` (fixed seed and generator version, train/val/test split), ``render`` of every
split per view set, ``train image`` (shared by every row), ``backproject`` (``--labels`` on test: the
DeepLab baseline), ``train points`` per model and seed (val picks ``best.safetensors``), ``predict
--continue`` on test, ``eval --json``. Every number is on the test split; rows compare by the mean
IoU over the classes the test rooms hold (``miou_test_classes``: the same classes for every row),
beside the benchmark's rule (``miou``).

What is done is the stages' own business: each command runs every time and keeps what its stamps
show up to date (synth completes its data set, render and backproject skip finished scenes, predict
``--continue`` keeps finished predictions); a training resumes its run folder (``--resume``, which
refuses other settings) and one that finished (``summary.json``) is kept. A row writes
``results/<budget>/<table>/<row>.json``; a row whose result was made with the same generator
version, budget and row settings is skipped, and one that holds fewer seeds than asked keeps its
seeds' scores and runs the others. RESULTS.md is regenerated after every row recorded
(``report.py``). A work folder (``experiments/work/<budget>-g<version>``) keeps the budget and
generator version it was made with (``WORK/budget.json``) and refuses others: use a fresh
``--work``. Sizes: ``budgets.py``; the rows and the paper's numbers: ``tables.py``.

``--dry-run`` runs every asked row on 4 tiny rooms with 2 training steps under ``--work`` (default:
a temporary folder) and writes its results there, never into ``experiments/results/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path[:0] = [str(HERE), str(REPO)]

from budgets import BUDGETS, Budget  # noqa: E402
from tables import TABLES, Row  # noqa: E402

from jpseg.io.atomic import write_text  # noqa: E402
from jpseg.io.layout import PredictionFiles, predictions_2d_dir, predictions_dir, views_dir  # noqa: E402
from jpseg.io.scannet import read_split  # noqa: E402
from jpseg.points.config import ABLATIONS  # noqa: E402
from jpseg.synth.dataset import GENERATOR_VERSION  # noqa: E402
from jpseg.train.common import SUMMARY_FILE  # noqa: E402

SPLITS = ("train", "val", "test")


def jpseg_cmd(*args: object) -> list[str]:
    """The command line that runs ``jpseg <args>`` with this interpreter."""
    return [sys.executable, "-m", "jpseg", *map(str, args)]


class Runner:
    """Runs the steps of rows under ``work``; every command line it runs or reuses is recorded."""

    def __init__(self, budget: Budget, work: Path, results: Path, seeds: int) -> None:
        self.budget, self.work, self.results, self.seeds = budget, work, results, seeds
        self.data = work / "data"
        self.commands: list[dict] = []  # of the row being run

    # -- running commands ------------------------------------------------------------------
    def run(self, args: list[str], capture: bool = False) -> str:
        """Run a jpseg command (it keeps what its stamps show up to date)."""
        line = " ".join(map(str, args[3:]))
        print(f"  $ jpseg {line}", flush=True)
        start = time.monotonic()
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
        proc = subprocess.run(
            args, cwd=self.work, env=env, stdout=subprocess.PIPE if capture else None, text=True
        )
        if proc.returncode != 0:
            raise RuntimeError(f"exit {proc.returncode}: jpseg {line}")
        self.commands.append({"command": "jpseg " + line, "seconds": round(time.monotonic() - start, 1)})
        return proc.stdout or ""

    # -- shared steps ------------------------------------------------------------------------
    def corpus(self) -> None:
        """Generate the budget's rooms and train/val/test split lists (``jpseg synth``)."""
        b = self.budget
        args = ["synth", self.data, "--scenes", b.scenes, "--seed", b.seed, "--val", b.val, "--test", b.test]
        args += ["--spacing", b.spacing] if b.spacing else []
        args += ["--frames", b.frames] if b.frames else []
        self.run(jpseg_cmd(*args, "--quiet"))

    def view_count(self, share: float) -> int | None:
        """``--max-views`` for the first ``share`` of the greedy order (None: every pick)."""
        if share >= 1:
            return self.budget.max_views
        full = self.budget.max_views or statistics.mean(
            json.loads(p.read_text())["selected"] for p in self.view_files(self.views("synthetic", 1.0))
        )
        return max(1, math.ceil(share * full))

    def view_files(self, out: Path, splits: tuple[str, ...] = SPLITS) -> list[Path]:
        """The ``views.json`` of every room of ``splits`` in the view set at ``out``."""
        source = "sfm" if out.name == "sfm" else "synthetic"
        return [views_dir(out, s, source) / "views.json" for split in splits for s in self.split(split)]

    def split(self, name: str) -> list[str]:
        """The corpus's scene ids of split ``name``."""
        return read_split(name, self.data)

    def views(self, source: str, share: float) -> Path:
        """Render every split into this view set's output root (``WORK/out/<set>``)."""
        count = None if source == "sfm" else self.view_count(share)
        out = self.work / "out" / view_set(source, count)
        for split in SPLITS:
            args = ["render", "--data-root", self.data, "--split", split, "--out", out, "--source", source]
            args += ["--view-size", self.budget.view_size] + (["--max-views", count] if count else [])
            self.run(jpseg_cmd(*args, "--quiet"))
        return out

    def image_weights(self) -> Path:
        """The 2D network, trained once on every synthetic view of the train rooms (val picks the best)."""
        out, run = self.views("synthetic", 1.0), self.work / "runs" / "image"
        args = ["train", "image", "--data-root", self.data, "--split", "train", "--val-split", "val"]
        self.train(
            [*args, "--out", out, "--run", run, "--encoder", self.budget.encoder, *self.budget.image_args],
            run,
        )
        return run / "best.safetensors"

    def features(self, source: str, share: float) -> Path:
        """Back-project the 2D network's features of a view set onto every room (and, on test, its
        labels: the DeepLab row); returns the set's output root."""
        weights, out = self.image_weights(), self.views(source, share)
        for split in SPLITS:
            args = [
                "backproject",
                "--data-root",
                self.data,
                "--split",
                split,
                "--out",
                out,
                "--source",
                source,
            ]
            args += ["--weights", weights] + (["--labels"] if split == "test" else [])
            self.run(jpseg_cmd(*args, "--quiet"))
        return out

    def train(self, args: list[str], run: Path) -> None:
        """A training: resumed when its run folder holds a checkpoint (``--resume`` refuses other
        settings), kept once finished (``summary.json``). Its time is its log's (every resumed
        part summed)."""
        line = "jpseg " + " ".join(map(str, args))
        if (run / SUMMARY_FILE).exists():
            self.commands.append({"command": line, "reused": True, "seconds": training_seconds(run)})
            return
        resume = ["--resume"] if (run / "resume.pt").exists() else []
        self.run(jpseg_cmd(*args, *resume, "--quiet"))
        self.commands[-1]["seconds"] = training_seconds(run)

    def point_weights(self, row: Row, seed: int) -> tuple[Path, Path]:
        """The row's model for ``seed`` (trained once, shared by rows that ask for the same) and
        the output root predict reads its features from."""
        out = self.features(row.source, row.views) if _uses_images(row) else self.work / "out" / "geometry"
        run = self.work / "runs" / f"points-{row.ablation}-{out.name}-s{seed}"
        args = ["train", "points", "--data-root", self.data, "--split", "train", "--val-split", "val"]
        args += ["--out", out, "--run", run, "--preset", self.budget.preset, "--ablation", row.ablation]
        self.train([*args, "--source", row.source, "--seed", seed, *self.budget.points_args], run)
        return run / "best.safetensors", out

    # -- one row -------------------------------------------------------------------------------
    def row(self, row: Row, seeds: list[int], before: dict | None = None) -> dict:
        """Score a row for ``seeds`` and record it: the seeds ``before`` (the row's standing result)
        holds keep their scores (``WORK/scores/.../seed<N>/eval.json``), the others run their steps."""
        self.commands = [{**c, "reused": True} for c in (before or {}).get("commands", [])]
        start = time.monotonic()
        self.corpus()
        folder = scores_folder(self.work, row)
        per_seed = []
        for seed in seeds:
            done = folder / f"seed{seed}" / "eval.json"
            if not (before and seed in before["seeds"] and done.exists()):
                preds = self.predict(row, seed, folder / f"seed{seed}")
                args = ["eval", preds, "--split", "test", "--data-root", self.data, "--json", "--quiet"]
                write_text(done, self.run(jpseg_cmd(*args), capture=True))
            per_seed.append(seed_scores(seed, json.loads(done.read_text())))
        return self.record(row, per_seed, time.monotonic() - start)

    def predict(self, row: Row, seed: int, folder: Path) -> Path:
        """Predict the test split (``--continue``: finished predictions of the same model and
        settings are kept) and copy its files to ``folder``; returns the folder of the row's
        ``<scene>.txt`` files."""
        target = folder / "predictions"
        shutil.rmtree(target, ignore_errors=True)
        folder.mkdir(parents=True, exist_ok=True)
        if not row.trained:  # the 2D network alone: backproject --labels wrote predictions-2d
            out = self.features(row.source, row.views)
            shutil.copytree(predictions_2d_dir(out), target)
            return target
        weights, out = self.point_weights(row, seed)
        args = ["predict", "--data-root", self.data, "--split", "test", "--out", out, "--weights", weights]
        args += ["--stride", row.stride, "--continue", "--quiet"]
        if _uses_images(row):
            args += ["--image-weights", self.image_weights()]
        self.run(jpseg_cmd(*args))
        target.mkdir()
        for scene in self.split("test"):
            files = PredictionFiles.of(predictions_dir(out), scene)
            for path in (files.txt, files.ply, files.json):
                shutil.copy2(path, target / path.name)
        return target

    def record(self, row: Row, per_seed: list[dict], seconds: float) -> dict:
        """Write the row's result JSON (its seeds' scores, their summed confusion, settings, commands)."""
        confusion = np.sum([s.pop("confusion") for s in per_seed], axis=0).tolist()  # over the seeds
        mious = [s["miou"] for s in per_seed]
        held = [s["miou_test_classes"] for s in per_seed]
        classes = {name: _mean([s["classes"][name] for s in per_seed]) for name in per_seed[0]["classes"]}
        max_views = self.view_count(row.views) if _row_views(row) == "synthetic" else None
        result = {
            "table": row.table,
            "row": row.key,
            "name": row.name,
            "budget": self.budget.name,
            "paper": {"miou": row.paper, "classes": row.paper_classes, **row.paper_extra},
            "settings": {**row_settings(row, self.budget), "max_views": max_views},
            "generator_version": GENERATOR_VERSION,
            "budget_settings": budget_settings(self.budget),
            "corpus": {
                "scenes": self.budget.scenes,
                "seed": self.budget.seed,
                **{split: len(self.split(split)) for split in SPLITS},
            },
            "seeds": [s["seed"] for s in per_seed],
            "per_seed": per_seed,
            "miou": _mean(mious),
            "miou_min": min(mious),
            "miou_max": max(mious),
            "miou_test_classes": _mean(held),
            "miou_test_classes_min": min(held),
            "miou_test_classes_max": max(held),
            "absent_from_test": per_seed[0]["absent_from_test"],
            "classes": classes,
            "confusion": confusion,
            "views": self.view_stats(row),
            "commands": _first_of_each(self.commands),
            "seconds": round(seconds, 1),
        }
        write_text(result_path(self.results, row), dumps(result))
        return result

    def view_stats(self, row: Row) -> dict | None:
        """Views a test scene and the vertex coverage they reach (Table 5's columns)."""
        source = _row_views(row)
        if source is None:
            return None
        out = self.work / "out" / view_set(source, None if source == "sfm" else self.view_count(row.views))
        metas = [json.loads(p.read_text()) for p in self.view_files(out, ("test",))]
        return {
            "views_per_scene": _mean([m["selected"] for m in metas]),
            "coverage": _mean([m["coverage"] for m in metas]),
        }


def result_path(results: Path, row: Row) -> Path:
    """Where a row's result lies under ``results`` (``results/<budget>``)."""
    return results / row.table / f"{row.key}.json"


def training_seconds(run: Path) -> float | None:
    """A finished training's time by its log (``log.csv``'s last ``elapsed_s``, resumed parts included)."""
    try:
        lines = (run / "log.csv").read_text().split()
        return float(lines[-1].split(",")[lines[0].split(",").index("elapsed_s")])
    except (OSError, ValueError, IndexError):
        return None


def view_set(source: str, count: int | None) -> str:
    """The output root (under ``WORK/out``) of a view set: ``sfm``, or ``synthetic-<views per
    scene>`` (``synthetic-all`` when uncapped)."""
    return "sfm" if source == "sfm" else f"synthetic-{count or 'all'}"


def scores_folder(work: Path, row: Row) -> Path:
    """Where a row's seeds keep their predictions and scores; rows with the same settings share it
    (Table 1's PointNet++ and Table 3's xyz, ...)."""
    return work / "scores" / f"{row.ablation or '2d'}-{row.source}-{row.views}-{row.stride}"


def dumps(result: dict) -> str:
    """A row as indented JSON, each list of plain numbers on one line (the confusion matrix: one
    line per ground-truth class)."""
    text = json.dumps(result, indent=1)
    # (a raw newline never occurs inside a JSON string, so only indented lists match)
    return re.sub(r"\[\n[-+0-9.eE,\s]*\]", lambda m: json.dumps(json.loads(m.group(0))), text) + "\n"


def seed_scores(seed: int, scores: dict) -> dict:
    """One seed's numbers from ``jpseg eval --json``: the benchmark's mIoU (a class the test rooms
    lack counts 0 when predicted, nothing when not), the mean over the classes the test rooms hold
    (the same classes for every row, so rows compare), per-class IoU, the classes absent and the
    41 × 41 confusion matrix (nyu40 ids, [ground truth][predicted])."""
    held = [c for c in scores["classes"] if c["tp"] + c["fn"] > 0]
    return {
        "seed": seed,
        "miou": scores["mean_iou"],
        "miou_test_classes": statistics.mean(c["iou"] for c in held) if held else None,
        "absent_from_test": [c["name"] for c in scores["classes"] if c["tp"] + c["fn"] == 0],
        "classes": {c["name"]: c["iou"] for c in scores["classes"]},
        "confusion": scores["confusion_matrix"]["rows_gt_cols_pred"],
    }


def _first_of_each(commands: list[dict]) -> list[dict]:
    """The commands in order, each command line once (shared steps are reached from several)."""
    seen: dict[str, dict] = {}
    for c in commands:
        seen.setdefault(c["command"], c)
    return list(seen.values())


def _uses_images(row: Row) -> bool:
    """Whether a trained row's point network takes image features."""
    return ABLATIONS[row.ablation]["use_image_features"]


def _row_views(row: Row) -> str | None:
    """The view source a row's labels come from (``sfm`` / ``synthetic``), None for geometry alone."""
    return None if row.trained and not _uses_images(row) else row.source


def budget_settings(budget: Budget) -> dict:
    """Everything a budget sets, as the work folder and each row record it (the view size as
    ``WxH``, tuples as lists: as read back)."""
    return json.loads(json.dumps({**dataclasses.asdict(budget), "view_size": str(budget.view_size)}))


def claim_work(work: Path, budget: Budget) -> str | None:
    """Record the budget and generator version a work folder is made with, or say how they differ
    from the ones it was (its run folders and scores go by name, so they must match)."""
    path, settings = work / "budget.json", {**budget_settings(budget), "generator_version": GENERATOR_VERSION}
    if not path.exists():
        write_text(path, json.dumps(settings, indent=1) + "\n")
        return None
    made = json.loads(path.read_text())
    changed = "; ".join(f"{k} {made.get(k)!r} → {v!r}" for k, v in settings.items() if made.get(k) != v)
    return f"{path}: made with other budget settings ({changed}); use a fresh --work" if changed else None


def row_settings(row: Row, budget: Budget) -> dict:
    """What a row's result records of the row itself (``record`` adds the view count it used)."""
    return {
        "ablation": row.ablation,
        "source": row.source,
        "views": row.views,
        "stride": row.stride,
        "preset": budget.preset if row.trained else None,
    }


def rerun_reason(made: dict, row: Row, budget: Budget) -> str | None:
    """Why a recorded row cannot stand for ``row`` asked of ``budget`` (None: it can)."""
    if made.get("generator_version") != GENERATOR_VERSION:
        return f"was made with generator v{made.get('generator_version')}"
    if made.get("budget_settings") != budget_settings(budget):
        return "was made with other budget settings"
    now, then = row_settings(row, budget), made.get("settings", {})
    changed = [f"{k} {then.get(k)!r} → {v!r}" for k, v in now.items() if then.get(k) != v]
    if changed:
        return f"was made with other row settings ({'; '.join(changed)})"
    return None


def recorded(path: Path) -> dict | None:
    """A row's recorded result (None when there is none); one that does not read raises ValueError."""
    if not path.exists():
        return None
    try:
        made = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: does not read as a row result ({exc})") from exc
    if not isinstance(made, dict) or not isinstance(made.get("seeds"), list):
        raise ValueError(f"{path}: does not read as a row result (no list of seeds)")
    return made


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.mean(values) if values else None


def main(argv: list[str] | None = None) -> int:
    """``paper.py TABLE --budget B [--dry-run] ...``: see the module's docstring. Exit 1 if a row failed."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("table", choices=[*TABLES, "all"])
    parser.add_argument("--budget", choices=list(BUDGETS), default="cpu")
    parser.add_argument("--dry-run", action="store_true", help="4 tiny rooms, 2 steps; results under --work")
    parser.add_argument(
        "--work", type=Path, help="work folder [experiments/work/<budget>; dry run: a temp folder]"
    )
    parser.add_argument("--seeds", type=int, help="seeds of every trained row [the budget's; dry run: 1]")
    parser.add_argument("--rows", nargs="+", help="only these rows (keys as in tables.py)")
    args = parser.parse_args(argv)

    budget = BUDGETS[args.budget].dry() if args.dry_run else BUDGETS[args.budget]
    if args.dry_run:
        work = args.work or Path(tempfile.mkdtemp(prefix=f"jpseg-dry-{args.budget}-"))
        results = work / "results" / args.budget
    else:
        work = args.work or HERE / "work" / f"{args.budget}-g{GENERATOR_VERSION}"
        results = HERE / "results" / args.budget
    work = work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    problem = claim_work(work, budget)
    if problem:
        print(f"paper.py: {problem}", file=sys.stderr)
        return 2
    runner = Runner(budget, work, results, args.seeds or budget.seeds)
    rows = [r for t in (TABLES if args.table == "all" else [args.table]) for r in TABLES[t]]
    rows = [r for r in rows if not args.rows or r.key in args.rows]
    print(f"{len(rows)} rows, budget {args.budget}{' (dry run)' if args.dry_run else ''}, work {work}")
    failed, start = [], time.monotonic()
    for row in rows:
        path = result_path(results, row)
        asked = list(range(runner.seeds if row.trained else 1))
        try:
            made = recorded(path)
        except ValueError as exc:
            print(f"{row.table} {row.key}: {exc}, rerun")
            made = None
        stale = rerun_reason(made, row, budget) if made else None
        if stale:
            print(f"{row.table} {row.key}: {path} {stale}, rerun")
            made = None
        elif made and set(asked) <= set(made["seeds"]):
            print(f"{row.table} {row.key}: done ({path}), skipped", flush=True)
            continue
        elif made:
            print(f"{row.table} {row.key}: {path} holds seeds {made['seeds']}, {len(asked)} asked, rerun")
        print(f"{row.table} {row.key}: started", flush=True)
        try:
            result = runner.row(row, sorted({*asked, *(made or {}).get("seeds", [])}), made)
        except (RuntimeError, OSError, KeyError, ValueError) as exc:
            print(f"{row.table} {row.key}: FAILED: {exc}", flush=True)
            failed.append(row.key)
            continue
        print(
            f"{row.table} {row.key}: mIoU {100 * (result['miou'] or 0):.1f} (paper {row.paper}), "
            f"{result['seconds']:.0f} s",
            flush=True,
        )
        import report

        report.write(results.parent, work / "RESULTS.md" if args.dry_run else HERE / "RESULTS.md")
    print(
        f"{len(rows) - len(failed)} of {len(rows)} rows ok in {time.monotonic() - start:.0f} s"
        + (f"; failed: {', '.join(failed)}" if failed else "")
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
