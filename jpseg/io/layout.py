"""Where jpseg writes things (DESIGN.md section 3).

``<root>/<scene id>/views/<source>/``     rendered views of one pose source (``sfm``, ``synthetic``)
``<root>/<scene id>/features/<source>/``  back-projected per-vertex features of one view set
``<root>/predictions/``                   ``<id>.txt``, ``<id>_labels.ply``, ``<id>.json`` of every scene
``<root>/predictions-2d/``                the 2D-only baseline of ``jpseg backproject --labels``
"""

from __future__ import annotations

import os
from pathlib import Path

POSE_SOURCES = ("sfm", "synthetic")


def output_root(option: str | Path | None = None) -> Path:
    """The output root: the option, else ``$JPSEG_OUT``, else ``./jpseg-out``."""
    return Path(option or os.environ.get("JPSEG_OUT") or "jpseg-out")


def scene_dir(root: Path, scene_id: str) -> Path:
    return root / scene_id


def views_dir(root: Path, scene_id: str, source: str) -> Path:
    return root / scene_id / "views" / source


def features_dir(root: Path, scene_id: str, source: str) -> Path:
    return root / scene_id / "features" / source


def predictions_dir(root: Path) -> Path:
    """Final predictions of the point network (what ``jpseg eval`` and the benchmark take)."""
    return root / "predictions"


def predictions_2d_dir(root: Path) -> Path:
    """The 2D-only ("DeepLab") baseline of ``jpseg backproject --labels``, kept apart from predictions/."""
    return root / "predictions-2d"


def file_stamp(path: Path) -> list[int]:
    """``[size, mtime_ns]`` of a file: how a stage's skip check records an input it read."""
    st = path.stat()
    return [st.st_size, st.st_mtime_ns]
