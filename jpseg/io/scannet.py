"""The ScanNet scene layout: scene folders, metadata, label map, ground truth, splits, exported poses.

The label map is the 15-column ``scannetv2-labels.combined.tsv`` (the copy the reference code and
its val ground truth used; in it "stack of chairs" is nyu40 40, otherprop). Ground truth comes from
``segs.json`` + ``aggregation.json`` as ScanNet's ``export_train_mesh_for_evaluation.py`` builds it
under Python 3; ``_vh_clean_2.labels.ply`` is the fallback when those files are absent.
"""

from __future__ import annotations

import csv
import functools
import glob
import io
import json
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from jpseg.errors import InputError, OptionError
from jpseg.io.layout import scene_id_problem
from jpseg.io.mesh import MESH_SUFFIXES, POINT_SUFFIXES, Mesh, read_mesh

SPLITS = ("train", "val", "test")
MESH_SUFFIX = "_vh_clean_2.ply"
LABELS_SUFFIX = "_vh_clean_2.labels.ply"
SEGS_SUFFIX = "_vh_clean_2.0.010000.segs.json"
AGGREGATION_SUFFIX = ".aggregation.json"


# ------------------------------------------------------------------------------------ label map


@functools.cache
def label_map() -> dict[str, int]:
    """raw_category -> nyu40 id, from the shipped 15-column tsv."""
    text = resources.files("jpseg.data").joinpath("scannetv2-labels.combined.tsv").read_text("utf-8")
    return read_label_map_text(text)


def read_label_map_text(text: str) -> dict[str, int]:
    """Parse a ``scannetv2-labels.combined.tsv`` (CRLF or LF) into raw_category -> nyu40 id."""
    rows = csv.DictReader(io.StringIO(text, newline=""), delimiter="\t")
    return {row["raw_category"]: int(row["nyu40id"]) for row in rows}


# ------------------------------------------------------------------------------------- metadata


def read_meta(path: str | Path) -> dict[str, str]:
    """Read a ScanNet ``<id>.txt`` (``key = value`` lines) into a dict of strings."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such metadata file", path)
    meta = {}
    for line in path.read_text("utf-8", errors="replace").splitlines():
        if " = " in line:
            key, value = line.split(" = ", 1)
            meta[key.strip()] = value.strip()
    return meta


def axis_alignment(meta: dict[str, str], path: str | Path = "<meta>") -> np.ndarray | None:
    """The ``axisAlignment`` 4x4 (row-major) of a metadata dict, or None if absent."""
    if "axisAlignment" not in meta:
        return None
    try:
        values = np.array([float(v) for v in meta["axisAlignment"].split()], dtype=np.float64)
    except ValueError:
        raise InputError("axisAlignment is not 16 numbers", path) from None
    if values.size != 16 or not np.isfinite(values).all():
        raise InputError("axisAlignment is not 16 finite numbers", path)
    return values.reshape(4, 4)


def read_matrix(path: str | Path) -> np.ndarray:
    """Read a 4x4 matrix text file (ScanNet pose / intrinsic layout; ``-inf`` allowed)."""
    path = Path(path)
    try:
        values = np.array(path.read_text().split(), dtype=np.float64)
    except FileNotFoundError:
        raise InputError("no such matrix file", path) from None
    except ValueError:
        raise InputError("matrix file holds non-numbers", path) from None
    if values.size != 16:
        raise InputError(f"expected 16 numbers, found {values.size}", path)
    return values.reshape(4, 4)


def format_matrix(matrix: np.ndarray) -> str:
    """A 4x4 matrix as ScanNet's exporter writes it: 4 lines of 4 ``%f`` numbers."""
    return "".join(" ".join(f"{v:f}" for v in row) + "\n" for row in np.asarray(matrix, np.float64))


def read_exported_poses(pose_dir: str | Path) -> list[tuple[int, np.ndarray]]:
    """(frame index, camera-to-world 4x4) for every ``pose/<i>.txt``, in frame order. Invalid
    (-inf/NaN) poses are included; check them with :func:`pose_is_valid`."""
    pose_dir = Path(pose_dir)
    found = []
    for p in pose_dir.glob("*.txt"):
        if p.stem.isdigit():
            found.append((int(p.stem), p))
    return [(i, read_matrix(p)) for i, p in sorted(found)]


def pose_is_valid(pose: np.ndarray) -> bool:
    """A camera-to-world pose is usable when every entry is finite (ScanNet marks lost tracking -inf)
    and it is a rigid motion: last row (0, 0, 0, 1), a rotation (orthonormal, determinant +1), to
    1e-2 (exported poses print 6 decimals, some tools 3); an all-zero or scaled matrix is not one."""
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        return False
    rot = pose[:3, :3]
    rigid = np.allclose(pose[3], [0, 0, 0, 1], atol=1e-2) and np.allclose(rot.T @ rot, np.eye(3), atol=1e-2)
    return bool(rigid and np.linalg.det(rot) > 0)


# ---------------------------------------------------------------------------------- ground truth


def ground_truth_from_aggregation(
    segs_path: str | Path, aggregation_path: str | Path, labels: dict[str, int] | None = None
) -> np.ndarray:
    """Per-vertex nyu40 ids from segs + aggregation, exactly as ScanNet's exporter (Python 3):
    label strings in order of first appearance, each writing all its segments; later writes win."""
    labels = label_map() if labels is None else labels
    segs = _read_json(segs_path)
    agg = _read_json(aggregation_path)
    try:
        seg_indices = np.asarray(segs["segIndices"], dtype=np.int64)
        segments_by_label: dict[str, list[int]] = {}
        for group in agg["segGroups"]:
            segments_by_label.setdefault(str(group["label"]), []).extend(int(s) for s in group["segments"])
    except (KeyError, TypeError, ValueError):
        raise InputError(
            "missing or malformed segIndices / segGroups (label, segments)", aggregation_path
        ) from None
    uniq, inverse = np.unique(seg_indices, return_inverse=True)
    seg_label = np.zeros(uniq.size, dtype=np.int32)
    for name, segments in segments_by_label.items():
        if name not in labels:
            raise InputError(f"label {name!r} is not in the ScanNet label map", aggregation_path)
        segments = np.asarray(segments, dtype=np.int64)
        pos = np.searchsorted(uniq, segments)
        unknown = (pos >= uniq.size) | (uniq[np.minimum(pos, uniq.size - 1)] != segments)
        if unknown.any():
            raise InputError(
                f"segment {int(segments[unknown][0])} of {name!r} is not in {segs_path}", aggregation_path
            )
        seg_label[pos] = labels[name]
    return seg_label[inverse]


def _read_json(path: str | Path) -> dict:
    path = Path(path)
    try:
        return json.loads(path.read_text("utf-8"))
    except FileNotFoundError:
        raise InputError("no such file", path) from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"invalid JSON ({exc})", path) from None


# ---------------------------------------------------------------------------------------- scenes


@dataclass(frozen=True)
class SceneRef:
    """One scene to process: its id, its folder (None for a bare mesh file) and its mesh file."""

    id: str
    mesh_path: Path
    folder: Path | None = None

    def file(self, suffix: str) -> Path | None:
        """``<folder>/<id><suffix>`` if the scene has a folder and the file exists."""
        if self.folder is None:
            return None
        p = self.folder / f"{self.id}{suffix}"
        return p if p.exists() else None

    def read_mesh(self) -> Mesh:
        return read_mesh(self.mesh_path)

    def meta(self) -> dict[str, str]:
        p = self.file(".txt")
        return read_meta(p) if p else {}

    def axis_alignment(self) -> np.ndarray | None:
        p = self.file(".txt")
        return axis_alignment(read_meta(p), p) if p else None

    def ground_truth_file(self) -> Path | None:
        """The file :meth:`ground_truth` reads: the segs of segs + aggregation (the benchmark's
        path), else labels.ply; None when the scene has neither."""
        segs = self.file(SEGS_SUFFIX)
        return segs if segs and self.file(AGGREGATION_SUFFIX) else self.file(LABELS_SUFFIX)

    def ground_truth(self) -> np.ndarray:
        """Per-vertex nyu40 ids: aggregation + segs (the benchmark's path), else labels.ply."""
        source = self.ground_truth_file()
        if source is not None and source.name.endswith(SEGS_SUFFIX):
            return ground_truth_from_aggregation(source, self.file(AGGREGATION_SUFFIX))
        if source is not None:
            mesh = read_mesh(source)
            if mesh.labels is None:
                raise InputError("labels.ply has no 'label' vertex property", source)
            return mesh.labels
        raise InputError(
            f"scene {self.id} has no ground truth (no segs/aggregation, no labels.ply)",
            self.folder or self.mesh_path,
        )


def scene_from_path(path: str | Path) -> SceneRef:
    """A scene from a ScanNet-style folder or a bare mesh file; its id is the folder's or the file's
    name, which must be able to name an output folder (:func:`jpseg.io.layout.scene_id_problem`)."""
    scene = _scene_from_path(Path(path))
    problem = scene_id_problem(scene.id)
    if problem:
        hint = "rename the folder" if scene.folder is not None else "name it with --id NAME"
        raise InputError(f"{problem}: {hint}", path)
    return scene


def _scene_from_path(path: Path) -> SceneRef:
    if path.is_dir():
        sid = path.resolve().name
        mesh = path / f"{sid}{MESH_SUFFIX}"
        if not mesh.is_file():
            candidates = sorted(
                p
                for p in path.iterdir()
                if p.suffix.lower() in MESH_SUFFIXES + POINT_SUFFIXES and not p.name.endswith(LABELS_SUFFIX)
            )
            if len(candidates) != 1:
                raise InputError(
                    f"no {sid}{MESH_SUFFIX} in the folder"
                    + (f" and {len(candidates)} other meshes" if candidates else ""),
                    path,
                )
            mesh = candidates[0]
        return SceneRef(sid, mesh, path)
    if path.is_file():
        stem = path.name[: -len(MESH_SUFFIX)] if path.name.endswith(MESH_SUFFIX) else path.stem
        folder = path.parent if path.name.endswith(MESH_SUFFIX) and path.parent.name == stem else None
        return SceneRef(stem, path, folder)
    raise InputError("no such scene folder or mesh file", path)


def data_root_from(option: str | Path | None) -> Path | None:
    """The data root: the option, else ``$JPSEG_DATA_ROOT``, else None."""
    value = option or os.environ.get("JPSEG_DATA_ROOT")
    return Path(value) if value else None


def check_split(split: str, option: str = "--split") -> None:
    """OptionError (naming ``option``) unless ``split`` is one of ScanNet's splits."""
    if split not in SPLITS:
        raise OptionError(option, f"unknown split {split!r} (choose from {', '.join(SPLITS)})")


def read_split(split: str, data_root: Path | None = None) -> list[str]:
    """Scene ids of a split: the data root's own ``scannetv2_<split>.txt`` if present, else the
    official list shipped with jpseg."""
    check_split(split)
    own = data_root / f"scannetv2_{split}.txt" if data_root else None
    if own is None or not own.is_file():
        return _split_ids(resources.files("jpseg.data").joinpath(f"scannetv2_{split}.txt").read_text())
    try:
        ids = _split_ids(own.read_text("utf-8"))
    except UnicodeDecodeError as exc:
        raise InputError(f"not a text file of scene ids (byte {exc.start} is not UTF-8)", own) from None
    for line, sid in enumerate(ids, 1):
        if problem := scene_id_problem(sid):
            raise InputError(f"scene {line}: {problem}", own)
    return ids


def _split_ids(text: str) -> list[str]:
    return [line.strip() for line in text.splitlines() if line.strip()]


def find_scene(data_root: Path, scene_id: str) -> SceneRef:
    """Locate a scene folder under a data root (directly, or under ``scans/`` / ``scans_test/``)."""
    for sub in ("", "scans", "scans_test"):
        folder = data_root / sub / scene_id
        if folder.is_dir():
            return scene_from_path(folder)
    raise InputError(f"scene {scene_id} not found (looked in ., scans/, scans_test/)", data_root)


def split_scenes(split: str, data_root: Path | None, missing: list[str] | None = None) -> list[SceneRef]:
    """All scenes of a split under a data root. With a ``missing`` list, scenes the data root lacks
    are appended to it instead of raising InputError."""
    if data_root is None:
        raise OptionError(
            "--data-root",
            f"the {split} split needs a data root: pass --data-root or set JPSEG_DATA_ROOT (or give scenes)",
        )
    if not data_root.is_dir():
        raise InputError("data root is not a folder", data_root)
    scenes = []
    for sid in read_split(split, data_root):
        try:
            scenes.append(find_scene(data_root, sid))
        except InputError:
            if missing is None:
                raise
            missing.append(sid)
    return scenes


def resolve_scenes(
    paths: tuple[str, ...] | list[str], data_root: Path | None = None, split: str | None = None
) -> list[SceneRef]:
    """Scenes named on a command line: folders, mesh files or glob patterns, and/or a split."""
    scenes: list[SceneRef] = []
    for p in paths:
        matches = [p] if Path(p).exists() or not glob.has_magic(p) else sorted(glob.glob(p))
        if not matches:
            raise InputError("pattern matches nothing", p)
        scenes.extend(scene_from_path(m) for m in matches)
    if split is not None:
        scenes.extend(split_scenes(split, data_root))
    seen: set[str] = set()
    unique = []
    for s in scenes:
        if s.id in seen:
            how = "naming each with --id NAME" if s.folder is None else "with another --out each"
            raise InputError(f"scene id {s.id} given twice ({s.mesh_path}): run them one at a time, {how}")
        seen.add(s.id)
        unique.append(s)
    return unique
