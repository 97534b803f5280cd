"""Vertex coverage of SfM views and of greedy-chosen synthetic views, per scene (the paper's Table 5
rows are prefixes of the greedy order: the first 10 %, 30 %, 50 %, 100 % of the views).

    python benchmarks/render_coverage.py DATA_ROOT [--scenes 4] [--out DIR]

Renders (or reuses, if up to date) both view sets of the first ``--scenes`` scenes of DATA_ROOT
(e.g. made by ``jpseg synth DATA_ROOT``) and prints one row per scene and the mean.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from jpseg.io.scannet import scene_from_path
from jpseg.render.options import RenderOptions
from jpseg.render.views import read_view_set
from jpseg.stages.render import run as render_scene

FRACTIONS = (0.1, 0.3, 0.5, 1.0)


def prefix_coverage(views: list[dict], fraction: float) -> tuple[int, float]:
    """Views in the first ``fraction`` of the greedy order and the coverage they reach."""
    if not views:
        return 0, 0.0
    n = max(1, int(round(fraction * len(views))))
    return n, views[n - 1]["coverage"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("data_root", type=Path)
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--out", type=Path, help="Output root (default: a temporary folder).")
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="jpseg-coverage-"))
    folders = sorted(
        p for p in [*args.data_root.glob("scene*"), *args.data_root.glob("scans/scene*")] if p.is_dir()
    )[: args.scenes]
    header = ["scene", "vertices", "SfM views", "SfM cov", "valid/2700", "seconds"]
    header += [f"{int(f * 100)}% views: n / cov" for f in FRACTIONS]
    print(" | ".join(header))
    rows = []
    for folder in folders:
        scene = scene_from_path(folder)
        syn = render_scene(scene, out, RenderOptions())
        sfm = render_scene(scene, out, RenderOptions(poses="sfm"))
        meta = read_view_set(syn.dir).meta
        prefixes = [prefix_coverage(meta["views"], f) for f in FRACTIONS]
        rows.append(
            [
                meta["num_vertices"],
                sfm.stats["views"],
                sfm.stats["coverage"],
                meta["valid"],
                syn.stats["seconds"],
            ]
            + [c for _, c in prefixes]
            + [n for n, _ in prefixes]
        )
        cells = [
            scene.id,
            str(meta["num_vertices"]),
            str(sfm.stats["views"]),
            f"{100 * sfm.stats['coverage']:.1f} %",
            str(meta["valid"]),
            f"{syn.stats['seconds']:.0f}",
        ]
        cells += [f"{n} / {100 * c:.1f} %" for n, c in prefixes]
        print(" | ".join(cells), flush=True)
    if rows:
        m = np.mean(np.array(rows, dtype=np.float64), axis=0)
        k = len(FRACTIONS)
        cells = ["mean", f"{m[0]:.0f}", f"{m[1]:.1f}", f"{100 * m[2]:.1f} %", f"{m[3]:.0f}", f"{m[4]:.0f}"]
        cells += [f"{m[5 + k + i]:.1f} / {100 * m[5 + i]:.1f} %" for i in range(k)]
        print(" | ".join(cells))


if __name__ == "__main__":
    main()
