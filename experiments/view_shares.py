"""Table 5's view question, looked into: the rows' IoU on the test vertices grouped by the smallest
share of the greedy view order that saw them. A vertex the first views missed has no image feature
in the smaller view sets, and the vertices they did see get fewer views to average. If more views
help through coverage, the gain should sit on the vertices only the larger sets saw; if through the
averaging, on the vertices every set saw.

    python experiments/view_shares.py --work WORK [--budget cpu]

Reads the test split's ground truth, each view set's per-vertex view counts (``backproject``'s
``counts.npy``) and Table 5's predictions under ``WORK`` (as ``paper.py`` left them, the seeds each
row lists); writes ``results/<budget>/investigations/shares.json``, which ``report.py`` shows under
Table 5.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from groups import by_view_sets, investigate  # noqa: E402
from paper import view_set  # noqa: E402
from tables import TABLE5  # noqa: E402


def measure(work: Path, folders: dict[str, list[Path]], view_counts: dict[str, int | None]) -> dict:
    """Table 5's rows' mIoU per vertex group and seed (``folders``: each row's seeds' predictions),
    and each group's size and mean views per vertex in every view set (``view_counts``: each share's
    label, e.g. "10 %", and its ``--max-views``, smallest share first)."""
    sets = {label: (view_set("synthetic", n), "synthetic") for label, n in view_counts.items()}

    def split(counts: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        left = np.ones(len(next(iter(counts.values()))), bool)  # not yet seen by a smaller share
        masks = {}
        for label in view_counts:
            masks[f"first seen at {label}"], left = left & (counts[label] > 0), left & (counts[label] == 0)
        return {**masks, "seen by none": left}

    return {**by_view_sets(work, folders, sets, split), "view_counts": view_counts}


def main(argv: list[str] | None = None) -> int:
    """``view_shares.py --work WORK [--budget B]``: see the module's docstring."""

    def shares(work: Path, folders: dict[str, list[Path]], made: dict[str, dict]) -> dict:
        joint = [row for row in TABLE5 if row.key.startswith("joint")]
        counts = {f"{round(100 * row.views)} %": made[row.key]["settings"]["max_views"] for row in joint}
        return measure(work, folders, counts)

    return investigate(__doc__, argv, "shares", TABLE5, shares)


if __name__ == "__main__":
    raise SystemExit(main())
