"""A view set on disk: ``views.json`` plus ``color/``, ``label/``, ``depth/`` and ``pose/`` per view.

``color/<name>.jpg`` RGB; ``label/<name>.png`` uint8 nyu40 ids (0 = no hit or unannotated; absent
when the scene has no ground truth); ``depth/<name>.png`` uint16 millimetres (0 = no hit);
``pose/<name>.txt`` the 4x4 camera-to-world pose in the mesh's stored frame, ScanNet text.
``views.json`` is written last, so a folder without it is an unfinished render.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jpseg.errors import InputError
from jpseg.io.atomic import write_text
from jpseg.io.layout import VIEWS_JSON
from jpseg.io.scannet import format_matrix, read_matrix
from jpseg.render.images import ViewImages, write_jpeg, write_png

FORMAT_VERSION = 3  # 2: greedy coverage counts the full-size views it picks; 3: misses are depth 0
IMAGE_FILES = {"color": ".jpg", "label": ".png", "depth": ".png", "pose": ".txt"}


def view_file(directory: Path, kind: str, name: str) -> Path:
    """``<directory>/<kind>/<name><suffix>`` for kind in color, label, depth, pose."""
    return Path(directory) / kind / f"{name}{IMAGE_FILES[kind]}"


def view_kinds(with_labels: bool) -> tuple[str, ...]:
    return ("color", "label", "depth", "pose") if with_labels else ("color", "depth", "pose")


def view_complete(directory: Path, name: str, with_labels: bool) -> bool:
    """Whether every file of one view exists."""
    return all(view_file(directory, k, name).is_file() for k in view_kinds(with_labels))


def write_view(directory: Path, name: str, pose: np.ndarray, images: ViewImages, quality: int = 95) -> None:
    """Write one view's files, each atomically."""
    write_jpeg(view_file(directory, "color", name), images.color, quality)
    if images.label is not None:
        write_png(view_file(directory, "label", name), images.label)
    write_png(view_file(directory, "depth", name), images.depth)
    write_text(view_file(directory, "pose", name), format_matrix(pose))


def remove_stale(directory: Path, names: list[str], with_labels: bool) -> int:
    """Delete view files that are not part of the current view set; returns how many."""
    keep = set(names)
    removed = 0
    for kind, suffix in IMAGE_FILES.items():
        folder = Path(directory) / kind
        if not folder.is_dir():
            continue
        drop_all = kind == "label" and not with_labels
        for p in folder.glob(f"*{suffix}"):
            if drop_all or p.name[: -len(suffix)] not in keep:
                p.unlink()
                removed += 1
    return removed


@dataclass(frozen=True)
class ViewSet:
    """A finished view set, read from its ``views.json``."""

    dir: Path
    meta: dict[str, Any]

    @property
    def scene_id(self) -> str:
        return self.meta["scene_id"]

    @property
    def source(self) -> str:
        return self.meta["source"]

    @property
    def width(self) -> int:
        return int(self.meta["width"])

    @property
    def height(self) -> int:
        return int(self.meta["height"])

    @property
    def intrinsic(self) -> np.ndarray:
        return np.array(self.meta["intrinsic"], dtype=np.float64)

    @property
    def names(self) -> list[str]:
        return [v["name"] for v in self.meta["views"]]

    @property
    def has_labels(self) -> bool:
        return bool(self.meta["label_images"])

    def pose(self, name: str) -> np.ndarray:
        return read_matrix(view_file(self.dir, "pose", name))

    def color_path(self, name: str) -> Path:
        return view_file(self.dir, "color", name)

    def label_path(self, name: str) -> Path:
        if not self.has_labels:
            raise InputError("this view set has no label images (the scene has no ground truth)", self.dir)
        return view_file(self.dir, "label", name)

    def depth_path(self, name: str) -> Path:
        return view_file(self.dir, "depth", name)


def read_view_set(directory: str | Path) -> ViewSet:
    """Open a finished view set folder; InputError if it is missing, unfinished or malformed."""
    directory = Path(directory)
    path = directory / VIEWS_JSON
    if not path.is_file():
        raise InputError(f"no {VIEWS_JSON}: not a finished view set (run jpseg render)", directory)
    try:
        meta = json.loads(path.read_text("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"invalid JSON ({exc})", path) from None
    required = ("scene_id", "source", "width", "height", "intrinsic", "views", "label_images")
    missing = [k for k in required if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise InputError(f"missing keys {', '.join(missing)}", path)
    if meta.get("format") != FORMAT_VERSION:
        raise InputError(f"view set format {meta.get('format')!r}, expected {FORMAT_VERSION}", path)
    if np.array(meta["intrinsic"]).shape != (3, 3):
        raise InputError("intrinsic is not a 3x3 matrix", path)
    return ViewSet(directory, meta)
