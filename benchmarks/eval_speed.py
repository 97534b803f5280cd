"""jpseg eval against a straightforward per-vertex Python loop of the same rules, on the same files.

    python benchmarks/eval_speed.py [--scenes 312] [--vertices 150000] [--loop-scenes 4] [--cli-runs 3]

Writes random ground truth / predictions (benchmark .txt files) to a temporary folder, times
``jpseg eval PRED --gt GT`` (the real command, in a subprocess; median of ``--cli-runs``) on all
scenes, times the library and the Python loop on the first ``--loop-scenes`` scenes, checks that
both give identical counts, and prints the per-vertex speed ratio.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jpseg.classes import VALID_CLASS_IDS
from jpseg.evaluate import class_scores, evaluate
from jpseg.io.benchmark import read_labels, write_labels

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers import loop_confusion  # noqa: E402 (the tests' reference: the official script's loop)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--scenes", type=int, default=312)
    ap.add_argument("--vertices", type=int, default=150_000)
    ap.add_argument("--loop-scenes", type=int, default=4)
    ap.add_argument("--cli-runs", type=int, default=3, help="CLI runs (the median is used)")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    ids = np.array([0, 22, 40, *VALID_CLASS_IDS])
    with tempfile.TemporaryDirectory() as tmp:
        gt_dir, pred_dir = Path(tmp, "gt"), Path(tmp, "pred")
        t = time.perf_counter()
        for i in range(args.scenes):
            n = int(rng.integers(args.vertices // 2, args.vertices * 3 // 2))
            gt = rng.choice(ids, n)
            pred = np.where(rng.random(n) < 0.7, gt, rng.choice(ids, n))
            write_labels(gt_dir / f"scene{i:04d}_00.txt", gt)
            write_labels(pred_dir / f"scene{i:04d}_00.txt", pred)
        total = sum(len(p.read_bytes().splitlines()) for p in gt_dir.glob("*.txt"))
        print(f"wrote {args.scenes} scenes, {total:,} vertices, in {time.perf_counter() - t:.1f} s")

        runs = []
        for _ in range(args.cli_runs):
            t = time.perf_counter()
            subprocess.run(
                [sys.executable, "-m", "jpseg", "eval", str(pred_dir), "--gt", str(gt_dir), "--quiet"],
                check=True,
            )
            runs.append(time.perf_counter() - t)
        cli_s = float(np.median(runs))
        print(
            f"jpseg eval (CLI, all scenes; median of {', '.join(f'{r:.2f}' for r in runs)} s): {cli_s:.2f} s "
            f"= {total / cli_s / 1e6:.1f} M vertices/s"
        )

        names = sorted(p.name for p in pred_dir.glob("*.txt") if p.name.startswith("scene"))[
            : args.loop_scenes
        ]
        pairs = [(pred_dir / n, gt_dir / n) for n in names]
        sub = sum(len(read_labels(g)) for _, g in pairs)
        t = time.perf_counter()
        result = evaluate((n, p, lambda g=g: read_labels(g)) for n, (p, g) in zip(names, pairs, strict=True))
        lib_s = time.perf_counter() - t
        t = time.perf_counter()
        same = bool((loop_confusion(pairs) == result.confusion).all())
        loop_s = time.perf_counter() - t
        print(
            f"same {len(names)} scenes ({sub:,} vertices): library {lib_s:.3f} s, Python loop {loop_s:.2f} s"
        )
        print(
            f"identical confusion matrices: {same}; mIoU "
            f"{np.mean([s.iou for s in class_scores(result.confusion)]):.4f}"
        )
        print(f"ratio (loop time / jpseg time, per vertex): {loop_s / lib_s:.0f}x")
        loop_rate = sub / loop_s
        print(
            f"official-style loop {loop_rate / 1e3:.0f} k vertices/s; jpseg eval CLI over it: "
            f"{total / cli_s / loop_rate:.0f}x (target >= 150x, and >= 20 M vertices/s)"
        )
        print(
            f"projected loop time for all scenes: {loop_s * total / sub / 60:.1f} min vs jpseg CLI "
            f"{cli_s:.1f} s"
        )


if __name__ == "__main__":
    main()
