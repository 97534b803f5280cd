"""The Python entry points, one per command, taking the commands' settings by the same names and
with the same defaults: both build their Options from the dataclasses in :data:`SETTINGS` through
:func:`jpseg.options.from_values`, and the commands call these functions::

    from jpseg import api
    api.predict("scene.ply", out="jpseg-out")          # as `jpseg predict scene.ply --out jpseg-out`
    api.predict(split="val", data_root="scannet", stride=0.9, resume=True)
    api.evaluate(split="val", data_root="scannet", out="jpseg-out")

Scenes are scene folders, mesh files or glob patterns (one, or a list), and/or a ``split``; a
nested Options may be given whole (``windows=WindowSettings(stride=0.9)``) or by its settings
(``stride=0.9``). An unknown name is a TypeError. Light to import: the stages load on first call.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from jpseg.errors import JpsegError
from jpseg.options import from_values
from jpseg.progress import NULL, Reporter
from jpseg.render.options import RenderOptions
from jpseg.stages.options import (
    BackprojectOptions,
    ColorizeOptions,
    EvaluateOptions,
    PredictOptions,
    Scenes,
    SynthOptions,
    ViewOptions,
)
from jpseg.train.config import (
    AverageSettings,
    ImageRun,
    ImageTrainConfig,
    PointsRun,
    PointsTrainConfig,
    TrainingScenes,
)

#: Each command's Options, whose fields are its settings (the CLI's options and these functions'
#: keyword arguments).
SETTINGS: dict[str, tuple[type, ...]] = {
    "render": (Scenes, RenderOptions),
    "backproject": (Scenes, BackprojectOptions),
    "predict": (Scenes, PredictOptions),
    "eval": (EvaluateOptions,),
    "colorize": (ColorizeOptions,),
    "view": (ViewOptions,),
    "synth": (SynthOptions,),
    "train image": (TrainingScenes, ImageRun, ImageTrainConfig),
    "train points": (TrainingScenes, PointsRun, PointsTrainConfig),
    "train average": (AverageSettings,),
}

ScenePaths = str | Path | list[str | Path] | tuple[str | Path, ...]


def options(command: str, settings: dict[str, Any]) -> tuple[Any, ...]:
    """The Options of ``command`` built from ``settings`` (names as the fields'), each checked."""
    values = dict(settings)
    built = tuple(from_values(cls, values) for cls in SETTINGS[command])
    if values:
        raise TypeError(f"{command}: unknown settings {', '.join(sorted(values))}")
    for each in built:
        each.check()
    return built


def _with_paths(scenes: ScenePaths | None, settings: dict[str, Any]) -> dict[str, Any]:
    if scenes is None:
        return settings
    paths = (scenes,) if isinstance(scenes, str | Path) else tuple(scenes)
    return {**settings, "paths": tuple(str(p) for p in paths)}


def render(scenes: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any):
    """``jpseg render``: each scene's view set (:class:`~jpseg.stages.common.SceneResults`)."""
    from jpseg.stages import render as stage

    selection, render_options = options("render", _with_paths(scenes, settings))
    return stage.run_scenes(selection, render_options, reporter)


def backproject(scenes: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any):
    """``jpseg backproject``: per-vertex image features of each scene (SceneResults)."""
    from jpseg.stages import backproject as stage

    selection, backproject_options = options("backproject", _with_paths(scenes, settings))
    return stage.run_scenes(selection, backproject_options, reporter)


def predict(scenes: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any):
    """``jpseg predict``: labels of every vertex of each scene (SceneResults; each summary is what
    ``<out>/predictions/<id>.json`` holds)."""
    from jpseg.stages import predict as stage

    selection, predict_options = options("predict", _with_paths(scenes, settings))
    return stage.run_scenes(selection, predict_options, reporter)


def evaluate(reporter: Reporter = NULL, **settings: Any):
    """``jpseg eval``: ScanNet-exact scores (:class:`~jpseg.stages.evaluate.EvaluateResult`; its
    ``to_json()`` is what ``--json`` prints)."""
    from jpseg.stages import evaluate as stage

    (evaluate_options,) = options("eval", settings)
    return stage.run(evaluate_options, reporter)


def colorize(mesh: str | Path | None = None, **settings: Any):
    """``jpseg colorize``: the coloured PLY and/or the preview of ``mesh``
    (:class:`~jpseg.stages.colorize.ColorizeResult`)."""
    from jpseg.stages import colorize as stage

    (colorize_options,) = options("colorize", {**settings, "mesh": mesh})
    return stage.run(colorize_options)


def view(paths: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any):
    """``jpseg view``: serve the scenes of ``paths`` in the browser; the running
    :class:`~jpseg.view.server.Viewer` (its ``url``; ``stop()`` it). JpsegError, saying how to install
    it, where viser (the extra ``jpseg[view]``) is missing."""
    (view_options,) = options("view", _with_paths(paths, settings))
    try:
        from jpseg.view.server import Viewer
    except ImportError as exc:
        if (exc.name or "").startswith("jpseg"):
            raise
        raise JpsegError(
            f"jpseg view needs viser, which is missing ({exc}): pip install 'jpseg[view]' "
            "(in a checkout: pip install -e '.[view]')"
        ) from None
    from jpseg.view.scenes import find_sources

    sources = find_sources(view_options.paths, view_options.out)
    o = view_options
    return Viewer(sources, o.host, o.port, o.max_faces, reporter)


def synth(out_dir: str | Path | None = None, reporter: Reporter = NULL, **settings: Any) -> dict[str, Any]:
    """``jpseg synth``: generate (or complete) a data set under ``out_dir``; its summary."""
    from jpseg.synth import SynthSettings, generate_dataset

    (synth_options,) = options("synth", {**settings, "out_dir": out_dir})
    o = synth_options
    settings_ = SynthSettings(o.scenes, o.seed, o.fractions(), o.sens, o.spacing, o.frames)
    return generate_dataset(Path(o.out_dir), settings_, o.force, reporter, o.workers)


def train_image(
    scenes: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any
) -> dict[str, Any]:
    """``jpseg train image``: train (or resume) the 2D network; the run's summary."""
    import torch

    from jpseg.image.config import NetworkConfig
    from jpseg.train.image import train_image as train

    values = _with_paths(scenes, settings)
    given_network = "network" in values
    data, run, config = options("train image", values)
    if not given_network:
        config.network = NetworkConfig.preset(run.encoder).to_dict()
    if run.threads:
        torch.set_num_threads(run.threads)
    return train(
        config,
        data.train_refs(),
        data.val_refs("val"),
        run.folder(data.root()),
        data.root(),
        run.device,
        resume=run.resume,
        force=run.force,
        reporter=reporter,
    )


def train_points(
    scenes: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any
) -> dict[str, Any]:
    """``jpseg train points``: train (or resume) the joint network; the run's summary."""
    from dataclasses import replace

    from jpseg.points.config import preset
    from jpseg.train.points import train_points as train

    values = _with_paths(scenes, settings)
    given_network = "network" in values
    data, run, config = options("train points", values)
    if not given_network:
        config = replace(config, network=preset(run.preset, run.ablation))
    return train(
        config,
        data.train_refs(),
        data.val_refs(),
        run.folder(data.root()),
        data.root(),
        run.device,
        resume=run.resume,
        force=run.force,
        reporter=reporter,
    )


def train_average(
    weights: ScenePaths | None = None, reporter: Reporter = NULL, **settings: Any
) -> dict[str, Any]:
    """``jpseg train average``: the mean of point weights files, BatchNorm re-estimated; its summary."""
    from jpseg.train.average import average_points

    values = settings if weights is None else {**settings, "weights": _with_paths(weights, {})["paths"]}
    (average_settings,) = options("train average", values)
    return average_points(average_settings, reporter)
