"""Table 3's image-feature question, looked into: the rows' IoU on the test vertices grouped by what
the 2D network alone said of them (Table 1's DeepLab row: the same SfM views and 2D network as
Table 3's image rows). Image features carry the 2D network's answer; if they help where it is right
and hurt where it is wrong, the joint network's gain over geometry alone is bounded by how often
the 2D network is right, and a stronger 2D network (a larger budget) should widen it.

    python experiments/image_help.py --work WORK [--budget cpu]

Reads the test split's ground truth, the SfM views' per-vertex view counts (``backproject``'s
``counts.npy``), the DeepLab row's labels and Table 3's predictions under ``WORK`` (as ``paper.py``
left them, the seeds each row lists); writes ``results/<budget>/investigations/image.json``, which
``report.py`` shows under Table 3.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from groups import investigate, score_groups  # noqa: E402
from paper import view_set  # noqa: E402
from tables import TABLE1, TABLE3  # noqa: E402

from jpseg.evaluate import read_prediction  # noqa: E402
from jpseg.io.layout import features_dir  # noqa: E402
from jpseg.io.scannet import SceneRef  # noqa: E402

#: the rows scored: Table 3's rows with normals, without and with image features
ROWS = tuple(row for row in TABLE3 if row.key.startswith("xyz+n"))
DEEPLAB = next(row for row in TABLE1 if row.key == "deeplab")


def measure(work: Path, folders: dict[str, list[Path]], labels_2d: Path) -> dict:
    """Table 3's rows' mIoU per seed (``folders``: each row's seeds' predictions) on the test
    vertices the 2D network labels right, labels wrong (``labels_2d``: its prediction folder), and
    no SfM view saw (it gave them a seen neighbour's label), with each group's size."""

    def groups(ref: SceneRef, truth: np.ndarray) -> dict[str, np.ndarray]:
        seen = np.load(features_dir(work / "out" / view_set("sfm", None), ref.id, "sfm") / "counts.npy") > 0
        right = read_prediction(labels_2d / f"{ref.id}.txt", len(truth)) == truth
        return {"the 2D network right": seen & right, "the 2D network wrong": seen & ~right, "no view": ~seen}

    return score_groups(work / "data", folders, groups)


def main(argv: list[str] | None = None) -> int:
    """``image_help.py --work WORK [--budget B]``: see the module's docstring."""

    def scored(work: Path, folders: dict[str, list[Path]], made: dict[str, dict]) -> dict:
        (labels_2d,) = folders.pop(DEEPLAB.key)  # (one run: nothing trained)
        return measure(work, folders, labels_2d)

    return investigate(__doc__, argv, "image", (DEEPLAB, *ROWS), scored)


if __name__ == "__main__":
    raise SystemExit(main())
