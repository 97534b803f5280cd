"""Do more training rooms help? The recipe's geometry-only network (step 2: ``lite``, xyz + normals +
scene encoder, 3000 steps, poly learning rate, seed 0) trained again on the first N of the recipe's
150 training rooms, scored on the same 10 val rooms, beside the recipe's own run on all 150.

    python experiments/rooms.py WORK_DIR [--rooms 75] [--fresh DATA_ROOT] [--into experiments/results/rooms]

WORK_DIR is a finished recipe (``examples/train_demo.sh``: ``WORK_DIR/points``). The N rooms get a
data root of their own (``WORK_DIR/points/data-N``: links to the recipe's scene folders and split
lists naming the N rooms and the val rooms); the run goes to ``WORK_DIR/points/run-geometry-N`` and
resumes when interrupted. Writes ``rooms.json`` and ``rooms.md`` into ``--into``: each run's val
mIoU at every validation and its best (a full run whose log is gone gives the validation its best
weights record). With ``--fresh`` each run's best also labels the val rooms of another data root
(rooms no checkpoint pick saw; predict with ``--vote segments``), scored pooled. The geometry-only
network is the cheaper of the two point networks to train (no image features) and learns only what
the rooms' shapes teach, so it asks the question most directly.
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
from pathlib import Path

from jpseg.weights import read_metadata

STEPS = 3000
TRAIN_ARGS = (
    *("--preset", "lite", "--ablation", "global", "--steps", str(STEPS), "--lr-schedule", "poly"),
    *("--val-split", "val", "--val-every", "1000", "--seed", "0", "--quiet"),
)


def subset_root(points: Path, rooms: int) -> Path:
    """``points/data-N``: the first ``rooms`` training rooms of ``points/data`` and its val rooms."""
    source = points / "data"
    train = (source / "scannetv2_train.txt").read_text().split()
    if rooms > len(train):
        raise SystemExit(f"{source}: {len(train)} training rooms, fewer than --rooms {rooms}")
    val = (source / "scannetv2_val.txt").read_text().split()
    root = points / f"data-{rooms}"
    (root / "scans").mkdir(parents=True, exist_ok=True)
    for sid in train[:rooms] + val:
        link = root / "scans" / sid
        if not link.exists():
            link.symlink_to((source / "scans" / sid).resolve(), target_is_directory=True)
    (root / "scannetv2_train.txt").write_text("".join(f"{s}\n" for s in train[:rooms]))
    (root / "scannetv2_val.txt").write_text("".join(f"{s}\n" for s in val))
    return root


def train(data: Path, out: Path, run: Path) -> None:
    """Train (or resume, or keep) the geometry-only network of the recipe's settings on ``data``."""
    done = (run / "best.safetensors").is_file() and validations(run)
    if done and done[-1][0] >= STEPS:
        return
    resume = ("--resume",) if (run / "resume.pt").is_file() else ()
    command = [
        sys.executable,
        "-m",
        "jpseg",
        "train",
        "points",
        "--data-root",
        str(data),
        "--out",
        str(out),
        "--run",
        str(run),
    ]
    subprocess.run([*command, *TRAIN_ARGS, *resume], check=True)


def validations(run: Path) -> list[tuple[int, float]]:
    """(step, val mIoU) of every validation in a run's log; without a log, the one its best records."""
    if not (run / "log.csv").is_file():
        training = read_metadata(run / "best.safetensors")["training"]
        return [(int(training["step"]), float(training["val"]["miou"]))]
    with (run / "log.csv").open() as f:
        return [(int(r["step"]), float(r["val_miou"])) for r in csv.DictReader(f) if r.get("val_miou")]


def fresh_miou(weights: Path, data: Path, out: Path) -> float:
    """Pooled mIoU of ``weights`` (geometry only, segment vote) on the val rooms of ``data``."""
    jpseg = [sys.executable, "-m", "jpseg"]
    common = ("--split", "val", "--data-root", str(data), "--quiet")
    # (predict's --continue keeps only predictions made from these weights and rooms; eval is quick)
    predict = [*jpseg, "predict", *common, "--out", str(out), "--weights", str(weights)]
    subprocess.run([*predict, "--vote", "segments", "--rotations", "1", "--continue"], check=True)
    scores = ("--output-file", str(out / "eval.txt"))
    subprocess.run([*jpseg, "eval", str(out / "predictions"), *common, *scores], check=True)
    return float(json.loads((out / "eval.json").read_text())["mean_iou"])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("work", type=Path)
    parser.add_argument("--rooms", type=int, default=75)
    parser.add_argument("--fresh", type=Path, help="a data root whose val rooms each run's best labels")
    parser.add_argument("--into", type=Path, default=Path(__file__).resolve().parent / "results" / "rooms")
    args = parser.parse_args(argv)
    points = args.work / "points"
    full = points / "run-geometry"
    if not (full / "best.safetensors").is_file():
        raise SystemExit(f"{full}: no trained network (run the recipe's step 2 first)")
    run = points / f"run-geometry-{args.rooms}"
    train(subset_root(points, args.rooms), points / "out", run)
    total = len((points / "data" / "scannetv2_train.txt").read_text().split())
    runs = {args.rooms: validations(run), total: validations(full)}
    fresh = {}
    if args.fresh:
        for n, r in ((args.rooms, run), (total, full)):
            fresh[n] = fresh_miou(r / "best.safetensors", args.fresh, points / f"fresh-geometry-{n}")
    result = {
        "question": "does the geometry-only network gain from more rooms (same steps and val rooms)?",
        "steps": STEPS,
        "val_rooms": len((points / "data" / "scannetv2_val.txt").read_text().split()),
        "runs": {
            str(n): {
                "val_miou": [{"step": s, "miou": m} for s, m in v],
                "best": max(m for _, m in v),
                **({"fresh_miou": fresh[n]} if n in fresh else {}),
            }
            for n, v in runs.items()
        },
        **({"fresh_rooms": str(args.fresh)} if args.fresh else {}),
    }
    args.into.mkdir(parents=True, exist_ok=True)
    (args.into / "rooms.json").write_text(json.dumps(result, indent=1) + "\n")
    steps = sorted({s for v in runs.values() for s, _ in v})
    lines = [
        f"# Training rooms: the geometry-only network, {STEPS} steps, on {result['val_rooms']} val rooms",
        "",
        "| training rooms | "
        + " | ".join(f"val mIoU at {s}" for s in steps)
        + " | best |"
        + (" fresh rooms, best's mIoU |" if fresh else ""),
        "| ---: | " + " | ".join("---:" for _ in steps) + " | ---: |" + (" ---: |" if fresh else ""),
    ]
    for n, v in runs.items():
        by_step = dict(v)
        cells = " | ".join(f"{100 * by_step[s]:.1f}" if s in by_step else "–" for s in steps)
        tail = f" {100 * fresh[n]:.1f} |" if n in fresh else ""
        lines.append(f"| {n} | {cells} | {100 * max(m for _, m in v):.1f} |{tail}")
    if fresh:
        count = len((args.fresh / "scannetv2_val.txt").read_text().split())
        lines += ["", f"Fresh rooms: the {count} val rooms of `{args.fresh}` (segments vote, one rotation)."]
    (args.into / "rooms.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
