"""The scenes ``jpseg view`` shows and the files each one's layers come from.

A PATH is a labelled PLY, an output root (every prediction in its ``predictions/``), a folder of
predictions, or a scene folder whose prediction is under ``--out``. A prediction written by ``jpseg
predict`` names, in its JSON's stamp, the input mesh it was made from: the scan's own colours come
from that mesh, and its scene folder's ground truth (segs + aggregation, else labels.ply) is read
as ``jpseg eval`` reads it. The 2D-only labels are those ``jpseg backproject --labels`` wrote to
the same output root's ``predictions-2d/``. A layer whose file is missing is not offered; one whose
file does not fit the prediction is left out with a note that says why.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jpseg.colorize import load_labelled
from jpseg.errors import InputError
from jpseg.geometry import choose_up, to_metres_z_up
from jpseg.io.layout import PredictionFiles, output_root, predictions_2d_dir, predictions_dir
from jpseg.io.mesh import Mesh, read_mesh
from jpseg.io.scannet import SceneRef, scene_from_path

LABELS_PLY = "_labels.ply"


@dataclass(frozen=True)
class Source:
    """Where one scene's layers come from: its labelled PLY, the input scene it was predicted from
    (None where unknown), the 2D-only labelled PLY (None where there is none), and the mesh's up
    axis and unit scale as predict recorded them (``up`` None: found from the floor)."""

    id: str
    prediction: Path
    scene: SceneRef | None = None
    labels_2d: Path | None = None
    up: str | None = None
    scale: float = 1.0


@dataclass
class ViewScene:
    """A scene read for viewing. ``mesh``: the prediction's vertices in metres with z up, its faces,
    labels and confidence, and as ``colors`` the scan's own colours (None where unknown);
    ``labels_2d`` and ``ground_truth``: nyu40 ids per vertex or None; ``notes``: the layers left out
    and why."""

    id: str
    mesh: Mesh
    labels_2d: np.ndarray | None
    ground_truth: np.ndarray | None
    notes: tuple[str, ...]


def find_sources(paths: tuple[str, ...] | list[str], out: str | Path | None = None) -> list[Source]:
    """The scenes that ``paths`` name (``out``: the output root of scene folders' predictions)."""
    found: list[Source] = []
    for given in paths:
        path = Path(given)
        if path.is_file():
            if path.suffix.lower() != ".ply":
                raise InputError("not a PLY: give a labelled PLY, an output root or a scene folder", path)
            found.append(source_of(path))
        elif (path / "predictions").is_dir():
            found += _predictions_in(predictions_dir(path), path)
        elif path.is_dir() and any(path.glob(f"*{LABELS_PLY}")):
            found += _predictions_in(path, path)
        elif path.is_dir():
            found.append(_scene_folder(path, out))
        else:
            raise InputError("no such file or folder", path)
    return found


def _predictions_in(folder: Path, given: Path) -> list[Source]:
    plys = sorted(folder.glob(f"*{LABELS_PLY}"))
    if not plys:
        raise InputError(
            f"no predictions in {folder} (jpseg predict writes <scene>{LABELS_PLY} there)", given
        )
    return [source_of(p) for p in plys]


def _scene_folder(folder: Path, out: str | Path | None) -> Source:
    try:
        scene = scene_from_path(folder)
    except InputError:
        raise InputError(
            "neither a scene folder, an output root (with predictions/) nor a folder of predictions", folder
        ) from None
    pred_dir = predictions_dir(output_root(out))
    ply = PredictionFiles.of(pred_dir, scene.id).ply
    if not ply.is_file():
        raise InputError(
            f"no prediction for scene {scene.id} in {pred_dir} (run jpseg predict on it, or give --out)"
        )
    found = source_of(ply)
    return Source(found.id, ply, scene, found.labels_2d, found.up, found.scale)


def source_of(ply: Path) -> Source:
    """A labelled PLY's scene: from its prediction JSON when predict wrote one beside it (the input
    scene, up axis and scale), and its 2D-only labels when the output root has them."""
    scene_id = ply.name[: -len(LABELS_PLY)] if ply.name.endswith(LABELS_PLY) else ply.stem
    files = PredictionFiles.of(ply.parent, scene_id)
    if files.ply != ply or not files.json.is_file():
        return Source(scene_id, ply)
    try:
        summary = json.loads(files.json.read_text("utf-8"))
        mesh = summary["stamp"]["inputs"]["mesh"]["path"]
        up, scale = str(summary["up"]), float(summary["scale"])
    except (OSError, ValueError, KeyError, TypeError):
        return Source(scene_id, ply)
    try:
        scene = scene_from_path(mesh)
    except InputError:
        scene = SceneRef(scene_id, Path(mesh))  # (its mesh gone: said when it is read)
    root = ply.parent.parent
    two_d = PredictionFiles.of(predictions_2d_dir(root), scene_id).ply
    has_2d = ply.parent == predictions_dir(root) and two_d.is_file()
    return Source(scene_id, ply, scene, two_d if has_2d else None, up, scale)


def load_scene(source: Source) -> ViewScene:
    """Read a scene's layers. InputError for a prediction that is no labelled PLY."""
    mesh = load_labelled(source.prediction, required=False)
    if mesh.labels is None:
        raise InputError("PLY has no 'label' vertex property (jpseg predict writes one)", source.prediction)
    notes: list[str] = []
    mesh.colors, ground_truth = _scan_layers(source.scene, mesh.num_vertices, notes)
    labels_2d = None
    if source.labels_2d is not None:
        labels_2d = _fitting(source.labels_2d, mesh.num_vertices, "2D-only labels", notes)
    up = source.up or choose_up(mesh)[0]
    mesh.vertices = to_metres_z_up(mesh.vertices, up, source.scale).astype(np.float32)
    return ViewScene(source.id, mesh, labels_2d, ground_truth, tuple(notes))


def _scan_layers(
    scene: SceneRef | None, vertices: int, notes: list[str]
) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The scan's own colours and the ground truth of the scene a prediction was made from."""
    if scene is None:
        return None, None
    try:
        own = read_mesh(scene.mesh_path)
    except InputError as exc:
        notes.append(f"no scan colours or ground truth: {exc}")
        return None, None
    if own.num_vertices != vertices:
        notes.append(
            f"no scan colours or ground truth: {scene.mesh_path} has {own.num_vertices} vertices, "
            f"the prediction {vertices}"
        )
        return None, None
    if scene.ground_truth_file() is None:
        return own.colors, None
    try:
        truth = scene.ground_truth()
    except InputError as exc:
        notes.append(f"no ground truth: {exc}")
        return own.colors, None
    if truth.size != vertices:
        notes.append(
            f"no ground truth: {scene.ground_truth_file()} labels {truth.size} vertices, "
            f"the mesh has {vertices}"
        )
        return own.colors, None
    return own.colors, truth


def _fitting(path: Path, vertices: int, what: str, notes: list[str]) -> np.ndarray | None:
    """The labels of a labelled PLY that has ``vertices`` vertices, else None and a note."""
    try:
        labels = load_labelled(path).labels
    except InputError as exc:
        notes.append(f"no {what}: {exc}")
        return None
    if labels.size != vertices:
        notes.append(f"no {what}: {path} has {labels.size} vertices, the prediction {vertices}")
        return None
    return labels
