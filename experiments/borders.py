"""Table 4's stride question, looked into: the rows' IoU on the test vertices grouped by how far
each lies from the nearest border of the 1.5 m stride's window cores. At that stride the cores tile
the floor without overlap, so a vertex near a core border sees context on one side only and gets
one vote; smaller strides give every vertex overlapping windows. If that is where overlap pays, the
gain should sit at the borders.

    python experiments/borders.py --work WORK [--budget cpu]

Reads the test split's ground truth and meshes and Table 4's predictions under ``WORK`` (as
``paper.py`` left them, the seeds each row lists); writes
``results/<budget>/investigations/borders.json``, which ``report.py`` shows under Table 4.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from groups import investigate, score_groups  # noqa: E402
from tables import TABLE4  # noqa: E402

from jpseg.io.scannet import SceneRef  # noqa: E402
from jpseg.points.settings import WindowSettings  # noqa: E402

#: the vertex groups: (name, lower, upper) bounds of the distance to the nearest core border (m)
GROUPS = (("under 0.15 m", 0.0, 0.15), ("0.15–0.45 m", 0.15, 0.45), ("0.45 m and more", 0.45, np.inf))


def border_distance(xyz: np.ndarray, settings: WindowSettings) -> np.ndarray:
    """Each vertex's distance in x–y to the nearest border of the window cores that tile the scene
    without overlap (stride = window; the grid starts at the scene's minimum less the padding)."""
    offset = (xyz[:, :2] - (xyz[:, :2].min(axis=0) - settings.padding)) % settings.window
    return np.minimum(offset, settings.window - offset).min(axis=1)


def measure(work: Path, folders: dict[str, list[Path]]) -> dict:
    """Table 4's rows' mIoU per border group and seed (``folders``: each row's seeds' predictions),
    and each group's size."""
    settings = WindowSettings()

    def groups(ref: SceneRef, truth: np.ndarray) -> dict[str, np.ndarray]:
        distance = border_distance(ref.read_mesh().vertices, settings)
        return {g: (distance >= lo) & (distance < hi) for g, lo, hi in GROUPS}

    result = score_groups(work / "data", folders, groups)
    return {"scenes": result.pop("scenes"), "window": settings.window, **result}


def main(argv: list[str] | None = None) -> int:
    """``borders.py --work WORK [--budget B]``: see the module's docstring."""
    return investigate(__doc__, argv, "borders", TABLE4, lambda work, folders, made: measure(work, folders))


if __name__ == "__main__":
    raise SystemExit(main())
