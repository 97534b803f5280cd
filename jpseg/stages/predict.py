"""One command from a mesh to labels: run whatever earlier stage is missing (synthetic-pose render,
back-projection with the image weights), then the point network's sliding window, and write the
scene's predictions. Finished stages are reused (each stage skips work whose outputs match its
inputs and settings); ``--continue`` skips whole scenes whose predictions exist.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from jpseg.classes import index_to_nyu40
from jpseg.errors import InputError
from jpseg.geometry import UP_AXES, orientation_warnings, vertex_normals
from jpseg.io.atomic import write_json, write_npy
from jpseg.io.benchmark import write_labels
from jpseg.io.layout import features_dir, predictions_dir, scene_dir, views_dir
from jpseg.io.mesh import Mesh, write_labelled_ply, write_ply
from jpseg.io.scannet import SceneRef
from jpseg.points.data import SceneArrays, read_features
from jpseg.points.network import JointNet, JointNetConfig
from jpseg.points.window import WindowSettings, sliding_window
from jpseg.progress import NULL, Reporter
from jpseg.render.views import VIEWS_JSON
from jpseg.stages.backproject import BackprojectOptions, backproject_scene
from jpseg.stages.render import RenderOptions, render_scene
from jpseg.weights import load_weights


def load_point_network(path: str | Path, device: torch.device | str = "cpu") -> JointNet:
    """A joint network from a jpseg ``points`` weights file, in eval mode on ``device``."""
    state, meta = load_weights(path, "points", device)
    config = meta.get("config", {})
    try:
        net = JointNet(JointNetConfig.from_dict(config.get("network", config)))
        net.load_state_dict(state)
    except (TypeError, ValueError, KeyError, RuntimeError) as exc:
        raise InputError(
            f"weights do not fit the point network they describe ({exc})".replace("\n", " "), path
        ) from None
    return net.to(device).eval()


@dataclass
class PredictOptions:
    """Everything ``jpseg predict`` decides for a scene besides the scene itself."""

    weights: Path
    image_weights: Path | None
    source: str = "synthetic"
    windows: WindowSettings = field(default_factory=WindowSettings)
    render: RenderOptions = field(default_factory=RenderOptions)
    up: str = "z"
    scale: float = 1.0
    save_scores: bool = False
    device: str = "cpu"
    force: bool = False


def prediction_paths(root: Path, scene_id: str) -> dict[str, Path]:
    out = predictions_dir(root)
    return {"txt": out / f"{scene_id}.txt", "ply": out / f"{scene_id}_labels.ply", "json": out / f"{scene_id}.json",
            "scores": out / f"{scene_id}_scores.npy"}  # fmt: skip


def prediction_done(root: Path, scene_id: str) -> bool:
    """True when a scene's predictions are complete (the JSON summary is written last)."""
    p = prediction_paths(root, scene_id)
    return p["json"].is_file() and p["txt"].is_file() and p["ply"].is_file()


def _converted(scene: SceneRef, mesh: Mesh, options: PredictOptions, root: Path) -> SceneRef:
    """The scene with its mesh brought to metres, z up, under the scene's output folder (vertex
    order unchanged). Written once: a converted mesh newer than its source is reused, so the later
    stages see unchanged inputs and skip their finished work."""
    if options.up == "z" and options.scale == 1.0:
        return scene
    path = scene_dir(root, scene.id) / f"{scene.id}_up{options.up}_scale{options.scale:g}.ply"
    if path.is_file() and path.stat().st_mtime_ns >= scene.mesh_path.stat().st_mtime_ns:
        return SceneRef(scene.id, path, None)
    v = mesh.vertices.astype(np.float64) * options.scale
    if options.up == "y":  # (x, y, z) y-up -> (x, -z, y) z-up: a right-handed rotation about x
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    fields = {
        "x": v[:, 0].astype(np.float32),
        "y": v[:, 1].astype(np.float32),
        "z": v[:, 2].astype(np.float32),
    }
    if mesh.colors is not None:
        fields.update(red=mesh.colors[:, 0], green=mesh.colors[:, 1], blue=mesh.colors[:, 2])
    write_ply(path, fields, mesh.faces, comments=(f"{scene.mesh_path} converted by jpseg: up {options.up}, "
                                                  f"scale {options.scale}",))  # fmt: skip
    return SceneRef(scene.id, path, None)


def _views(scene: SceneRef, root: Path, options: PredictOptions, reporter: Reporter) -> dict[str, Any]:
    """Make sure the scene has a finished view set of the source: one the user rendered (with any
    settings) is used as it is; only a missing one is rendered, with predict's settings."""
    done = views_dir(root, scene.id, options.source) / VIEWS_JSON
    if done.is_file() and not options.force:
        return {"scene_id": scene.id, "dir": str(done.parent), "skipped": True, "reused": True}
    return render_scene(
        scene, root, _render_options(options), force=options.force, reporter=reporter
    ).summary()


def _render_options(options: PredictOptions) -> RenderOptions:
    """Predict's render settings for its pose source (SfM views are never capped)."""
    render = replace(options.render, poses=options.source)
    return replace(render, max_views=None, coverage=None) if options.source == "sfm" else render


def check_options(options: PredictOptions) -> None:
    """Raise InputError for settings that cannot work, before any scene is touched."""
    if options.up not in UP_AXES or not options.scale > 0:
        raise InputError(f"--up must be one of {', '.join(UP_AXES)} and --scale positive")
    _render_options(options).check()


def predict_scene(scene: SceneRef, root: Path, options: PredictOptions, net: JointNet,
                  reporter: Reporter = NULL) -> dict[str, Any]:  # fmt: skip
    """Label every vertex of one scene; returns the JSON summary that is also written."""
    check_options(options)
    paths = prediction_paths(root, scene.id)
    for stale in (paths["json"], paths["scores"]):  # the JSON marks finished predictions: drop it first
        stale.unlink(missing_ok=True)
    timings: dict[str, float] = {}
    t = time.perf_counter()
    mesh = scene.read_mesh()
    if scene.folder is None and options.up == "z" and options.scale == 1.0:
        for w in orientation_warnings(mesh):
            reporter.warn(f"{scene.mesh_path}: {w}")
    work = _converted(scene, mesh, options, root)
    if work is not scene:
        mesh = work.read_mesh()
    cfg = net.config
    stages: dict[str, Any] = {}
    image = None
    if cfg.use_image_features:
        if mesh.is_point_cloud:
            raise InputError("has no faces: image features need a triangle mesh to render", scene.mesh_path)
        stages["render"] = _views(work, root, options, reporter)
        timings["render"] = time.perf_counter() - t
        t = time.perf_counter()
        bp = backproject_scene(work, root, options.image_weights, BackprojectOptions(source=options.source),
                               device=options.device, force=options.force, reporter=reporter)  # fmt: skip
        stages["backproject"] = bp.summary()
        image = read_features(features_dir(root, scene.id, options.source) / "features.npy", mesh.num_vertices,
                              cfg.image_feature_dim)  # fmt: skip
        timings["backproject"] = time.perf_counter() - t
        t = time.perf_counter()
    arrays = SceneArrays(scene.id, mesh.vertices, vertex_normals(mesh.vertices, mesh.faces),
                         np.zeros(0, np.uint8), image)  # fmt: skip
    feats = arrays.point_features(np.arange(mesh.num_vertices), cfg)
    result = sliding_window(net, mesh.vertices, feats, options.windows, options.device, reporter)
    timings["points"] = time.perf_counter() - t
    labels = index_to_nyu40(result.labels(mesh.vertices))
    write_labels(paths["txt"], labels)
    write_labelled_ply(paths["ply"], mesh.vertices, mesh.faces, labels)
    if options.save_scores:
        votes = np.maximum(result.votes, 1)[:, None]
        write_npy(paths["scores"], (result.scores / votes).astype(np.float16))
    summary = {
        "scene_id": scene.id,
        "mesh": str(scene.mesh_path),
        "num_vertices": mesh.num_vertices,
        "weights": str(options.weights),
        "image_weights": str(options.image_weights) if cfg.use_image_features else None,
        "network": cfg.preset,
        "inputs": {
            "normals": cfg.use_normals,
            "global_context": cfg.use_scene,
            "image_features": cfg.use_image_features,
        },  # fmt: skip
        "source": options.source if cfg.use_image_features else None,
        "window_settings": options.windows.to_dict(),  # (stats add "windows", their count)
        "device": str(options.device),
        "up": options.up,
        "scale": options.scale,
        **result.stats,
        "stages": stages,
        "timings": {k: round(v, 3) for k, v in timings.items()},
        "outputs": {k: str(p) for k, p in paths.items() if k != "scores" or options.save_scores},
    }
    write_json(paths["json"], summary)
    return summary
