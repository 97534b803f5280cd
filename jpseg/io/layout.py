"""Every path and file name jpseg writes (DESIGN.md section 3).

``<root>/<scene id>/scene.json``          which input owns this scene id
``<root>/<scene id>/views/<source>/``     rendered views of one pose source (``sfm``, ``synthetic``)
``<root>/<scene id>/features/<source>/``  back-projected per-vertex features of one view set
``<root>/<scene id>/<id>_up<u>_scale<s>.ply`` a bare mesh converted to metres, z up
``<root>/predictions/``                   ``<id>.txt``, ``<id>_labels.ply``, ``<id>.json`` of every scene
``<root>/predictions-2d/``                the 2D-only baseline of ``jpseg backproject --labels``
``<root>/reports/``                       ``jpseg eval``'s reports (kept out of predictions/)

Each stage folder holds ``stamp.json`` (:mod:`jpseg.io.stamp`), written last.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

POSE_SOURCES = ("sfm", "synthetic")
VIEWS_JSON = "views.json"
STARTED_JSON = "started.json"
FEATURE_FILES = ("features.npy", "probs.npy", "counts.npy")
FEATURES_JSON = "features.json"
EVAL_REPORT = "semantic_label_evaluation.txt"


#: Folders of an output root that are not scenes' (and ``runs/``, training's default): no scene id.
ROOT_FOLDERS = ("predictions", "predictions-2d", "reports", "runs")


def scene_id_problem(scene_id: str) -> str | None:
    """Why ``scene_id`` cannot name a folder of an output root (None when it can): it must be one
    plain folder name that none of jpseg's own folders has."""
    if scene_id in ("", ".", "..") or any(c in scene_id for c in "/\\\0"):
        return f"scene id {scene_id!r} is not a plain folder name"
    if scene_id in ROOT_FOLDERS:
        return f"scene id {scene_id!r} is the name of jpseg's own {scene_id}/ folder"
    return None


def output_root(option: str | Path | None = None) -> Path:
    """The output root: the option, else ``$JPSEG_OUT``, else ``./jpseg-out``."""
    return Path(option or os.environ.get("JPSEG_OUT") or "jpseg-out")


def scene_dir(root: Path, scene_id: str) -> Path:
    """A scene's own output folder: its views, features and claim."""
    return root / scene_id


def scene_claim_file(root: Path, scene_id: str) -> Path:
    """Which input owns the scene id under this root (see :func:`jpseg.stages.common.claim_scene`)."""
    return scene_dir(root, scene_id) / "scene.json"


def converted_mesh(root: Path, scene_id: str, up: str, scale: float, flipped: bool = False) -> Path:
    return scene_dir(root, scene_id) / f"{scene_id}_up{up}_scale{scale:g}{'_flipped' if flipped else ''}.ply"


def views_dir(root: Path, scene_id: str, source: str) -> Path:
    return scene_dir(root, scene_id) / "views" / source


def features_dir(root: Path, scene_id: str, source: str) -> Path:
    return scene_dir(root, scene_id) / "features" / source


def predictions_dir(root: Path) -> Path:
    """Final predictions of the point network (what ``jpseg eval`` and the benchmark take)."""
    return root / "predictions"


def predictions_2d_dir(root: Path) -> Path:
    """The 2D-only ("DeepLab") baseline of ``jpseg backproject --labels``, kept apart from predictions/."""
    return root / "predictions-2d"


def reports_dir(root: Path) -> Path:
    """Where ``jpseg eval`` writes its reports by default (never into predictions/)."""
    return root / "reports"


@dataclass(frozen=True)
class PredictionFiles:
    """The files of one scene's prediction in a predictions folder; the JSON is written last."""

    txt: Path
    ply: Path
    json: Path
    scores: Path

    @classmethod
    def of(cls, folder: Path, scene_id: str) -> PredictionFiles:
        return cls(
            folder / f"{scene_id}.txt",
            folder / f"{scene_id}_labels.ply",
            folder / f"{scene_id}.json",
            folder / f"{scene_id}_scores.npy",
        )

    def complete(self) -> bool:
        return self.json.is_file() and self.txt.is_file() and self.ply.is_file()
