"""The paper's Tables 1, 3, 4 and 5 on generated rooms, through the public ``jpseg`` commands only.

    python experiments/paper.py table3 --budget cpu               # fill Table 3 (resumable)
    python experiments/paper.py all --budget full --dry-run       # every row, a few steps, exits 0
    python experiments/paper.py table1 --rows deeplab --seeds 3 --commit

Steps, each skipped when done from the same inputs (a marker under ``WORK/steps/`` per command line,
stage format version and image weights' hash; a training is resumed from ``resume.pt`` or skipped
once ``summary.json`` exists only when its ``inputs.json``, the command line and a digest of the
stage stamps of the rooms it reads, still match, else it is moved to ``WORK/runs/stale/`` and redone;
a seed's test scores only when the point and image weights' hashes, the test rooms' stamps and the
stride match): ``jpseg synth`` (fixed seed and generator version,
train/val/test split), ``render`` of every split per view set, ``train image`` (shared by every
row), ``backproject`` (``--labels`` on test: the DeepLab baseline), ``train points`` per model and
seed (val picks ``best.safetensors``), ``predict`` on test, ``eval --json``. Every number is on the
test split; rows compare by the mean IoU over the classes the test rooms hold (``miou_test_classes``:
the same classes for every row), beside the benchmark's rule (``miou``). A row writes
``results/<budget>/<table>/<row>.json``; once that exists the row's steps are only checked (each
skipped when done from the same inputs) and it is skipped when every seed's scores are reused, else
recorded again. RESULTS.md is regenerated after every row recorded (``report.py``). A result made
with another generator version is rerun, in a work folder of its own
(``experiments/work/<budget>-g<version>``); one made with other budget or row settings, or with
fewer seeds than asked, is rerun too (the seeds it holds keep their scores). A work
folder keeps the budget and generator version it was made with (``WORK/budget.json``) and refuses others
(its steps would not match): use a fresh ``--work``. Sizes and CPU times: ``budgets.py``;
the rows and the paper's numbers: ``tables.py``.

``--dry-run`` runs every asked row on 4 tiny rooms with 2 training steps under ``--work`` (default:
a temporary folder) and writes its results there, never into ``experiments/results/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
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
from jpseg.io.layout import predictions_2d_dir, predictions_dir, views_dir  # noqa: E402
from jpseg.io.scannet import read_split  # noqa: E402
from jpseg.io.stamp import sha256  # noqa: E402
from jpseg.render.views import FORMAT_VERSION as RENDER_VERSION  # noqa: E402
from jpseg.stages.backproject import FORMAT_VERSION as BACKPROJECT_VERSION  # noqa: E402
from jpseg.synth.dataset import GENERATOR_VERSION  # noqa: E402

SPLITS = ("train", "val", "test")
#: beside a training's run folder and a seed's scores: what they were made from
INPUTS_JSON = "inputs.json"
#: the code a row's numbers come from (``dirty``: uncommitted changes there)
CODE = ("jpseg", "experiments", ":!experiments/results", ":!experiments/RESULTS.md")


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
    def run(
        self, args: list[str], marker: str | None = None, capture: bool = False, made_of: str = ""
    ) -> str:
        """Run a jpseg command (skipped when an earlier success of the same command line and
        ``made_of`` wrote ``marker``: ``made_of`` names what the stage's stamp holds beyond the
        command line, its format version and the weights' hash; a change reruns it, and the stage's
        own stamps decide what is redone)."""
        line = " ".join(map(str, args[3:]))
        done = step_marker(self.work, marker, line, made_of) if marker else None
        if done is not None and done.exists():
            self.commands.append({**json.loads(done.read_text()), "reused": True})
            return ""
        print(f"  $ jpseg {line}", flush=True)
        start = time.monotonic()
        env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), os.environ.get("PYTHONPATH", "")])}
        proc = subprocess.run(
            args, cwd=self.work, env=env, stdout=subprocess.PIPE if capture else None, text=True
        )
        if proc.returncode != 0:
            raise RuntimeError(f"exit {proc.returncode}: jpseg {line}")
        record = {"command": "jpseg " + line, "seconds": round(time.monotonic() - start, 1)}
        self.commands.append(record)
        if done is not None:
            write_text(done, json.dumps(record))
        return proc.stdout or ""

    # -- shared steps ------------------------------------------------------------------------
    def corpus(self) -> None:
        """Generate the budget's rooms and train/val/test split lists (``jpseg synth``)."""
        b = self.budget
        args = ["synth", self.data, "--scenes", b.scenes, "--seed", b.seed, "--val", b.val, "--test", b.test]
        args += ["--spacing", b.spacing] if b.spacing else []
        args += ["--frames", b.frames] if b.frames else []
        self.run(jpseg_cmd(*args, "--quiet"), marker=f"synth-g{GENERATOR_VERSION}")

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
            args = [
                "render",
                "--data-root",
                self.data,
                "--split",
                split,
                "--out",
                out,
                "--source",
                source,
                "--view-size",
                self.budget.view_size,
            ]
            args += ["--max-views", count] if count else []
            self.run(
                jpseg_cmd(*args, "--quiet"), marker=f"render-{out.name}-{split}", made_of=f"v{RENDER_VERSION}"
            )
        return out

    def image_weights(self) -> Path:
        """The 2D network, trained once on every synthetic view of the train rooms (val picks the best)."""
        out, run = self.views("synthetic", 1.0), self.work / "runs" / "image"
        self.train(
            [
                "train",
                "image",
                "--data-root",
                self.data,
                "--split",
                "train",
                "--val-split",
                "val",
                "--out",
                out,
                "--run",
                run,
                "--encoder",
                self.budget.encoder,
                *self.budget.image_args,
            ],
            run,
            self.stamps(out, ("train", "val"), ("views",)),
        )
        return run / "best.safetensors"

    def features(self, source: str, share: float) -> Path:
        """Back-project the 2D network's features of a view set onto every room (and, on test, its
        labels: the DeepLab row); returns the set's output root."""
        weights, out = self.image_weights(), self.views(source, share)
        made_of = f"v{BACKPROJECT_VERSION} {sha256(weights)}"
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
                "--weights",
                weights,
            ] + (["--labels"] if split == "test" else [])
            self.run(jpseg_cmd(*args, "--quiet"), marker=f"backproject-{out.name}-{split}", made_of=made_of)
        return out

    def stamps(
        self, out: Path, splits: tuple[str, ...], stages: tuple[str, ...] = ("views", "features")
    ) -> str:
        """One digest of the rooms of ``splits`` (the split lists) and of their ``stages``' stamps
        under ``out``: what a training or a score is made from; a stage that redoes a room changes it."""
        digest = hashlib.sha256()
        for split in splits:
            for scene in self.split(split):
                digest.update(f"{split} {scene}\n".encode())
                for stage in stages:
                    for path in sorted((out / scene / stage).glob("*/stamp.json")):
                        digest.update(str(path.relative_to(out)).encode() + path.read_bytes())
        return digest.hexdigest()

    def train(self, args: list[str], run: Path, inputs: str) -> None:
        """A training: skipped once it finished, resumed when interrupted, both only from the same
        command line and ``inputs`` (:meth:`stamps` of the rooms it reads; ``WORK/runs/<run>/inputs.json``);
        one made from others is moved to ``WORK/runs/stale/`` and trained again. Its time is its
        log's (every resumed part summed)."""
        line = "jpseg " + " ".join(map(str, args))
        key, made = {"command": line, "inputs": inputs}, run / INPUTS_JSON
        if run.exists() and (not made.exists() or json.loads(made.read_text()) != key):
            stale = self.work / "runs" / "stale" / f"{run.name}-{time.strftime('%Y%m%d-%H%M%S')}"
            why = "its command or inputs differ" if made.exists() else f"it has no {INPUTS_JSON}"
            print(
                f"  {run.name}: made from other inputs ({why}), moved to {stale}; training again", flush=True
            )
            stale.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(run, stale)
        if (run / "summary.json").exists():
            self.commands.append({"command": line, "reused": True, "seconds": training_seconds(run)})
            return
        run.mkdir(parents=True, exist_ok=True)
        write_text(made, json.dumps(key, indent=1) + "\n")
        resume = ["--resume"] if (run / "resume.pt").exists() else []
        self.run(jpseg_cmd(*args, *resume, "--quiet"))
        self.commands[-1]["seconds"] = training_seconds(run)

    def point_weights(self, row: Row, seed: int) -> tuple[Path, Path]:
        """The row's model for ``seed`` (trained once, shared by rows that ask for the same) and
        the output root predict reads its features from."""
        from jpseg.points.config import ABLATIONS  # light: no torch

        uses_images = ABLATIONS[row.ablation]["use_image_features"]
        out = self.features(row.source, row.views) if uses_images else self.work / "out" / "geometry"
        run = self.work / "runs" / f"points-{row.ablation}-{out.name}-s{seed}"
        self.train(
            [
                "train",
                "points",
                "--data-root",
                self.data,
                "--split",
                "train",
                "--val-split",
                "val",
                "--out",
                out,
                "--run",
                run,
                "--preset",
                self.budget.preset,
                "--ablation",
                row.ablation,
                "--source",
                row.source,
                "--seed",
                seed,
                *self.budget.points_args,
            ],
            run,
            self.stamps(out, ("train", "val")),
        )
        return run / "best.safetensors", out

    # -- one row -------------------------------------------------------------------------------
    def row(self, row: Row, seeds: list[int], before: dict | None = None) -> dict | None:
        """Walk a row's steps for ``seeds`` (each skipped when done from the same inputs) and score
        them; records the result, or gives None when the recorded one (``before``) still stands: every
        seed's scores were reused."""
        self.commands = []
        start = time.monotonic()
        self.corpus()
        folder = scores_folder(self.work, row)
        per_seed = []
        for seed in seeds:
            done, log, made = (
                folder / f"seed{seed}" / name for name in ("eval.json", "commands.json", INPUTS_JSON)
            )
            first = len(self.commands)
            key = self.score_inputs(row, seed)
            then = json.loads(made.read_text()) if made.exists() else None
            if done.exists() and then is not None and {**then, "commit": None} == {**key, "commit": None}:
                self.commands += [{**c, "reused": True} for c in json.loads(log.read_text())]
                key = then
            else:
                if done.exists():
                    print(
                        f"  {folder.name} seed {seed}: scored from other inputs or code, scored again",
                        flush=True,
                    )
                    done.unlink()
                preds = self.predict(row, seed, folder / f"seed{seed}")
                text = self.run(
                    jpseg_cmd(
                        "eval", preds, "--split", "test", "--data-root", self.data, "--json", "--quiet"
                    ),
                    capture=True,
                )
                key = self.score_inputs(row, seed)  # (as predict left the test rooms' stamps)
                write_text(log, json.dumps(self.commands[first:], indent=1))
                write_text(made, json.dumps(key, indent=1) + "\n")
                write_text(done, text)
            per_seed.append({**seed_scores(seed, json.loads(done.read_text())), "commit": key["commit"]})
        if before is not None and same_seeds(before.get("per_seed", []), per_seed):
            return None
        return self.record(row, per_seed, time.monotonic() - start)

    def score_inputs(self, row: Row, seed: int) -> dict:
        """What one seed's test scores are made from (its steps run or are skipped here first): the
        point weights' and image weights' hashes, the test rooms' stamps, the stride and the commit
        (recorded, not compared: a commit that changes no input keeps the scores)."""
        from jpseg.points.config import ABLATIONS  # light: no torch

        if row.trained:
            weights, out = self.point_weights(row, seed)
            images = ABLATIONS[row.ablation]["use_image_features"]
        else:
            weights, out, images = None, self.features(row.source, row.views), True
        return {
            "weights": sha256(weights) if weights else None,
            "image_weights": sha256(self.image_weights()) if images else None,
            "test": self.stamps(out, ("test",)),
            "stride": row.stride if row.trained else None,
            "commit": _git("rev-parse", "HEAD"),
        }

    def predict(self, row: Row, seed: int, folder: Path) -> Path:
        """Predict the test split; returns the folder of the row's ``<scene>.txt`` files."""
        target = folder / "predictions"
        shutil.rmtree(target, ignore_errors=True)
        folder.mkdir(parents=True, exist_ok=True)
        if not row.trained:  # the 2D network alone: backproject --labels wrote predictions-2d
            out = self.features(row.source, row.views)
            shutil.copytree(predictions_2d_dir(out), target)
            return target
        weights, out = self.point_weights(row, seed)
        args = [
            "predict",
            "--data-root",
            self.data,
            "--split",
            "test",
            "--out",
            out,
            "--weights",
            weights,
            "--stride",
            row.stride,
            "--quiet",
        ]
        from jpseg.points.config import ABLATIONS

        if ABLATIONS[row.ablation]["use_image_features"]:
            args += ["--image-weights", self.image_weights()]
        shutil.rmtree(predictions_dir(out), ignore_errors=True)
        self.run(jpseg_cmd(*args))
        shutil.move(predictions_dir(out), target)
        return target

    def record(self, row: Row, per_seed: list[dict], seconds: float) -> dict:
        """Write the row's result JSON (its seeds' scores, their summed confusion, settings, commands)."""
        confusion = np.sum([s.pop("confusion") for s in per_seed], axis=0).tolist()  # over the seeds
        mious = [s["miou"] for s in per_seed]
        held = [s["miou_test_classes"] for s in per_seed]
        classes = {name: _mean([s["classes"][name] for s in per_seed]) for name in per_seed[0]["classes"]}
        result = {
            "table": row.table,
            "row": row.key,
            "name": row.name,
            "budget": self.budget.name,
            "paper": {"miou": row.paper, "classes": row.paper_classes, **row.paper_extra},
            "settings": {
                **row_settings(row, self.budget),
                "max_views": self.view_count(row.views) if _row_views(row) == "synthetic" else None,
            },
            "commit": _git("rev-parse", "HEAD"),
            "dirty": bool(_git("status", "--porcelain", "--", *CODE)),
            "seed_commits": sorted({s["commit"] for s in per_seed}),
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


def same_seeds(held: list[dict], now: list[dict]) -> bool:
    """Whether a recorded result's seeds (``held``) are the ones just scored (``now``): each entry
    compares on the fields it holds (one recorded before a field existed lacks it)."""
    return len(held) == len(now) and all(
        {k: n.get(k) for k in h} == h for h, n in zip(held, now, strict=True)
    )


def step_marker(work: Path, marker: str, line: str, made_of: str = "") -> Path:
    """The file that says a command (``line``: its arguments after ``jpseg``) succeeded, made of ``made_of``."""
    return work / "steps" / f"{marker}-{hashlib.sha1((line + made_of).encode()).hexdigest()[:10]}.json"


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


def _row_views(row: Row) -> str | None:
    """The view source a row's labels come from (``sfm`` / ``synthetic``), None for geometry alone."""
    from jpseg.points.config import ABLATIONS  # light: no torch

    if row.ablation is not None and not ABLATIONS[row.ablation]["use_image_features"]:
        return None
    return row.source


def budget_settings(budget: Budget) -> dict:
    """Everything a budget sets, as the work folder and each row record it."""
    return json.loads(json.dumps(dataclasses.asdict(budget)))  # (tuples as lists, as read back)


def claim_work(work: Path, budget: Budget) -> str | None:
    """Record the budget and generator version a work folder is made with, or say how they differ
    from the ones it was (its trainings and scores are reused by name, so they must match)."""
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
    """Why a recorded row cannot stand for ``row`` asked of ``budget`` (None: it can, if its seeds'
    steps and scores still match the work folder's, which :meth:`Runner.row` checks)."""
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


def _commit(files: list[Path], message: str) -> None:
    """Commit ``files`` alone, when they changed; a failure is said in one line and the run goes on."""
    names = [str(f) for f in files]
    if (
        subprocess.run(["git", "add", "--", *names], cwd=REPO).returncode == 0
        and not subprocess.run(["git", "diff", "--cached", "--quiet", "--", *names], cwd=REPO).returncode
    ):
        return
    proc = subprocess.run(
        ["git", "commit", "-q", "-m", message, "--", *names], cwd=REPO, capture_output=True, text=True
    )
    if proc.returncode:
        print(
            f"paper.py: git commit of {message!r} failed: {(proc.stderr or proc.stdout).strip()}", flush=True
        )


def _git(*args: str) -> str:
    proc = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True)
    return proc.stdout.strip()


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
    parser.add_argument("--commit", action="store_true", help="git commit each row's result and RESULTS.md")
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
        held = [] if made is None or stale else made["seeds"]
        if stale:
            print(f"{row.table} {row.key}: {path} {stale}, rerun")
        elif made and not set(asked) <= set(held):
            print(f"{row.table} {row.key}: {path} holds seeds {held}, {len(asked)} asked, rerun")
        print(f"{row.table} {row.key}: {'checked' if made and not stale else 'started'}", flush=True)
        try:
            result = runner.row(row, sorted({*asked, *held}), None if stale else made)
        except (RuntimeError, OSError, KeyError, ValueError) as exc:
            print(f"{row.table} {row.key}: FAILED: {exc}", flush=True)
            failed.append(row.key)
            continue
        if result is None:
            print(f"{row.table} {row.key}: done ({path}), its steps and scores match, skipped", flush=True)
            continue
        print(
            f"{row.table} {row.key}: mIoU {100 * (result['miou'] or 0):.1f} (paper {row.paper}), "
            f"{result['seconds']:.0f} s",
            flush=True,
        )
        import report

        report.write(results.parent, work / "RESULTS.md" if args.dry_run else HERE / "RESULTS.md")
        if args.commit and not args.dry_run:
            _commit(
                [path, HERE / "RESULTS.md", *results.glob("*.png")],
                f"experiments: {args.budget} {row.table} {row.key}",
            )
    print(
        f"{len(rows) - len(failed)} of {len(rows)} rows ok in {time.monotonic() - start:.0f} s"
        + (f"; failed: {', '.join(failed)}" if failed else "")
    )
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
