"""Table 1's pose question, looked into: the rows' IoU on the test vertices split by which view set
saw them. The SfM views (the scan's trajectory) see fewer vertices than the synthetic ones; a vertex
no view saw has no image feature, so the joint network labels it from geometry alone. If that is
why synthetic poses win, the two joint rows should score alike on the vertices both view sets saw
and part on the ones only the synthetic views saw.

    python experiments/coverage.py --work WORK [--budget cpu]

Reads the test split's ground truth, both view sets' per-vertex view counts (``backproject``'s
``counts.npy``) and the rows' predictions under ``WORK`` (as ``paper.py`` left them); writes
``results/<budget>/investigations/coverage.json``, which ``report.py`` shows under Table 1.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from paper import dumps, scores_folder, view_set  # noqa: E402
from tables import TABLE1  # noqa: E402

from jpseg.evaluate import class_scores, confusion_matrix, read_prediction  # noqa: E402
from jpseg.io.layout import features_dir  # noqa: E402
from jpseg.io.scannet import find_scene  # noqa: E402

#: the vertex groups: (name, seen by the SfM views, seen by the synthetic views)
GROUPS = (("both", True, True), ("synthetic only", False, True), ("SfM only", True, False),
          ("neither", False, False))  # fmt: skip


def held_miou(confusion: np.ndarray) -> float | None:
    """Mean IoU over the classes the counted vertices hold (None when they hold none)."""
    ious = [s.iou for s in class_scores(confusion) if s.tp + s.fn > 0]
    return statistics.mean(ious) if ious else None


def measure(work: Path, seeds: dict[str, list[int]], synthetic_views: int | None) -> dict:
    """Table 1's rows' mIoU per vertex group and seed (``seeds``: each row's, as its result lists
    them; confusions summed over the test scenes), and each group's size and mean views per vertex
    in both view sets (``synthetic_views``: the synthetic set's cap, as the synthetic row ran)."""
    data = work / "data"
    scenes = (data / "scannetv2_test.txt").read_text().split()
    roots = {"sfm": view_set("sfm", None), "synthetic": view_set("synthetic", synthetic_views)}
    folders = {row.key: [scores_folder(work, row) / f"seed{seed}" / "predictions" for seed in seeds[row.key]]
               for row in TABLE1}  # fmt: skip
    confusion = {(key, s, g[0]): np.zeros((41, 41), np.int64)
                 for key in folders for s in range(len(folders[key])) for g in GROUPS}  # fmt: skip
    sizes = dict.fromkeys((g[0] for g in GROUPS), 0)
    views = {(name, g[0]): 0 for name in roots for g in GROUPS}
    for scene in scenes:
        truth = find_scene(data, scene).ground_truth()
        counts = {
            name: np.load(features_dir(work / "out" / root, scene, name) / "counts.npy")
            for name, root in roots.items()
        }
        seen = {name: c > 0 for name, c in counts.items()}
        masks = {g: (seen["sfm"] == by_sfm) & (seen["synthetic"] == by_syn) for g, by_sfm, by_syn in GROUPS}
        for g, mask in masks.items():
            sizes[g] += int(mask.sum())
            for name in roots:
                views[(name, g)] += int(counts[name][mask].sum())
        for key in folders:
            for s, folder in enumerate(folders[key]):
                pred = read_prediction(folder / f"{scene}.txt", len(truth))
                for g, mask in masks.items():
                    confusion[(key, s, g)] += confusion_matrix(truth[mask], pred[mask]).astype(np.int64)
    total = sum(sizes.values())
    return {
        "scenes": len(scenes),
        "groups": {g: {"vertices": n, "share": n / total,
                       "views_per_vertex": {name: views[(name, g)] / max(n, 1) for name in roots}}
                   for g, n in sizes.items()},
        "rows": {key: {g[0]: [held_miou(confusion[(key, s, g[0])]) for s in range(len(folders[key]))]
                       for g in GROUPS} for key in folders},
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, required=True, help="paper.py's --work folder")
    parser.add_argument("--budget", default="cpu")
    args = parser.parse_args(argv)
    rows = {row.key: json.loads((HERE / "results" / args.budget / "table1" / f"{row.key}.json").read_text())
            for row in TABLE1}  # fmt: skip
    seeds = {key: r["seeds"] for key, r in rows.items()}
    result = measure(args.work, seeds, rows["ours-syn"]["settings"]["max_views"])
    path = HERE / "results" / args.budget / "investigations" / "coverage.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(dumps(result))
    tmp.replace(path)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
