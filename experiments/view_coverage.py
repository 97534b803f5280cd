"""Table 1's pose question, looked into: the rows' IoU on the test vertices split by which view set
saw them. The SfM views (the scan's trajectory) see fewer vertices than the synthetic ones; a vertex
no view saw has no image feature, so the joint network labels it from geometry alone. If that is
why synthetic poses win, the two joint rows should score alike on the vertices both view sets saw
and part on the ones only the synthetic views saw.

    python experiments/view_coverage.py --work WORK [--budget cpu]

Reads the test split's ground truth, both view sets' per-vertex view counts (``backproject``'s
``counts.npy``) and the rows' predictions under ``WORK`` (as ``paper.py`` left them, the seeds each
row lists); writes ``results/<budget>/investigations/coverage.json``, which ``report.py`` shows
under Table 1.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from groups import investigation_args, prediction_folders, score_groups, write_investigation  # noqa: E402
from paper import view_set  # noqa: E402
from tables import TABLE1  # noqa: E402

from jpseg.io.layout import features_dir  # noqa: E402
from jpseg.io.scannet import SceneRef  # noqa: E402

#: the vertex groups: (name, seen by the SfM views, seen by the synthetic views)
GROUPS = (("both", True, True), ("synthetic only", False, True), ("SfM only", True, False),
          ("neither", False, False))  # fmt: skip


def measure(work: Path, folders: dict[str, list[Path]], synthetic_views: int | None) -> dict:
    """Table 1's rows' mIoU per vertex group and seed (``folders``: each row's seeds' predictions),
    and each group's size and mean views per vertex in both view sets (``synthetic_views``: the
    synthetic set's cap, as the synthetic row ran)."""
    roots = {"sfm": view_set("sfm", None), "synthetic": view_set("synthetic", synthetic_views)}
    views = {(name, g[0]): 0 for name in roots for g in GROUPS}

    def groups(ref: SceneRef) -> dict[str, np.ndarray]:
        counts = {name: np.load(features_dir(work / "out" / root, ref.id, name) / "counts.npy")
                  for name, root in roots.items()}  # fmt: skip
        masks = {g: ((counts["sfm"] > 0) == by_sfm) & ((counts["synthetic"] > 0) == by_syn)
                 for g, by_sfm, by_syn in GROUPS}  # fmt: skip
        for g, mask in masks.items():
            for name in roots:
                views[(name, g)] += int(counts[name][mask].sum())
        return masks

    sizes, rows = score_groups(work / "data", folders, groups)
    total = sum(sizes.values())
    return {
        "scenes": len((work / "data" / "scannetv2_test.txt").read_text().split()),
        "groups": {g: {"vertices": n, "share": n / total,
                       "views_per_vertex": {name: views[(name, g)] / max(n, 1) for name in roots}}
                   for g, n in sizes.items()},
        "rows": rows,
    }  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    work, results = investigation_args(__doc__, argv)
    synthetic = json.loads((results / "table1" / "ours-syn.json").read_text())["settings"]["max_views"]
    result = measure(work, prediction_folders(work, results, TABLE1), synthetic)
    write_investigation(results, "coverage", result)
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
