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

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from groups import by_view_sets, investigate  # noqa: E402
from paper import view_set  # noqa: E402
from tables import TABLE1  # noqa: E402

#: the vertex groups: (name, seen by the SfM views, seen by the synthetic views)
GROUPS = (
    ("both", True, True),
    ("synthetic only", False, True),
    ("SfM only", True, False),
    ("neither", False, False),
)


def measure(work: Path, folders: dict[str, list[Path]], synthetic_views: int | None) -> dict:
    """Table 1's rows' mIoU per vertex group and seed (``folders``: each row's seeds' predictions),
    and each group's size and mean views per vertex in both view sets (``synthetic_views``: the
    synthetic set's cap, as the synthetic row ran)."""
    sets = {
        "sfm": (view_set("sfm", None), "sfm"),
        "synthetic": (view_set("synthetic", synthetic_views), "synthetic"),
    }

    def split(counts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            g: ((counts["sfm"] > 0) == by_sfm) & ((counts["synthetic"] > 0) == by_syn)
            for g, by_sfm, by_syn in GROUPS
        }

    return by_view_sets(work, folders, sets, split)


def main(argv: list[str] | None = None) -> int:
    """``view_coverage.py --work WORK [--budget B]``: see the module's docstring."""
    return investigate(
        __doc__,
        argv,
        "coverage",
        TABLE1,
        lambda work, folders, made: measure(work, folders, made["ours-syn"]["settings"]["max_views"]),
    )


if __name__ == "__main__":
    raise SystemExit(main())
