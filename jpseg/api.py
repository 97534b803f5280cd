"""The Python entry points, one per command, with the commands' defaults (the Options dataclasses in
:mod:`jpseg.stages.options` and :mod:`jpseg.render.options` hold them for both)::

    from jpseg import api
    summary = api.predict("scene.ply", out="jpseg-out")          # as `jpseg predict scene.ply --out jpseg-out`
    api.evaluate(split="val", data_root="scannet", out="jpseg-out")

A scene is a scene folder, a mesh file or a :class:`~jpseg.io.scannet.SceneRef`; options are the
fields of the stage's Options (``windows=WindowSettings(stride=0.9)`` for predict's window).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from jpseg.errors import OptionError
from jpseg.evaluate import Evaluation
from jpseg.io.layout import output_root
from jpseg.io.scannet import SceneRef, scene_from_path
from jpseg.progress import NULL, Reporter
from jpseg.render.options import RenderOptions
from jpseg.stages import backproject as _backproject
from jpseg.stages import evaluate as _evaluate
from jpseg.stages import predict as _predict
from jpseg.stages import render as _render
from jpseg.stages.common import claim_scene
from jpseg.stages.options import BackprojectOptions, EvaluateOptions, PredictOptions


def _scene(scene: str | Path | SceneRef, scene_id: str | None) -> SceneRef:
    ref = scene if isinstance(scene, SceneRef) else scene_from_path(scene)
    if scene_id and ref.folder is not None:
        raise OptionError("--id", "names a bare mesh; a scene folder's id is its folder name")
    return replace(ref, id=scene_id) if scene_id else ref


def render(
    scene: str | Path | SceneRef,
    out: str | Path | None = None,
    force: bool = False,
    reporter: Reporter = NULL,
    scene_id: str | None = None,
    **options: Any,
) -> dict[str, Any]:
    """``jpseg render``: the scene's view set; ``options`` are :class:`RenderOptions` fields."""
    ref, root = _scene(scene, scene_id), output_root(out)
    claim_scene(root, ref, force, reporter)
    return _render.run(ref, root, RenderOptions(**options), force, reporter).summary()


def backproject(
    scene: str | Path | SceneRef,
    out: str | Path | None = None,
    force: bool = False,
    reporter: Reporter = NULL,
    scene_id: str | None = None,
    **options: Any,
) -> dict[str, Any]:
    """``jpseg backproject``: per-vertex image features; ``options`` are :class:`BackprojectOptions` fields."""
    ref, root = _scene(scene, scene_id), output_root(out)
    claim_scene(root, ref, force, reporter)
    return _backproject.run(ref, root, BackprojectOptions(**options), force, reporter).summary()


def predict(
    scene: str | Path | SceneRef,
    out: str | Path | None = None,
    force: bool = False,
    reporter: Reporter = NULL,
    scene_id: str | None = None,
    **options: Any,
) -> dict[str, Any]:
    """``jpseg predict``: label every vertex; returns the summary written to ``<out>/predictions/<id>.json``.
    ``options`` are :class:`PredictOptions` fields."""
    return _predict.run(
        _scene(scene, scene_id), output_root(out), PredictOptions(**options), force, reporter
    ).stats


def evaluate(reporter: Reporter = NULL, **options: Any) -> Evaluation:
    """``jpseg eval``: ScanNet-exact scores; ``options`` are :class:`EvaluateOptions` fields."""
    return _evaluate.run(EvaluateOptions(**options), reporter).evaluation
