"""The predict stage: one scene from its mesh to labels. It runs the earlier stages it needs
(render, back-projection: each reuses its finished output only when the stamp matches), then the
point network's sliding window, and writes the scene's predictions.

The point weights record the pipeline that made the features they were trained on (image
network, pose source, view settings: ``training.pipeline``, see ``weights_format.md``); predict
takes those as its defaults and refuses another combination unless ``allow_mismatch``
(:func:`jpseg.provenance.resolve_pipeline`). The network is loaded once for all the scenes of a
run (:class:`PointModel`).

A bare mesh in another frame (``up`` y, ``scale`` millimetres) is converted to metres, z up, for
the stages; the labelled PLY is written in the input's own frame and units.
"""

from __future__ import annotations

import functools
import hashlib
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from jpseg.classes import index_to_nyu40
from jpseg.device import resolve_device
from jpseg.errors import InputError, OptionError
from jpseg.geometry import choose_up, floor_faces_down, orientation_warnings, surface_normals, to_metres_z_up
from jpseg.io.atomic import write_npy
from jpseg.io.benchmark import write_prediction
from jpseg.io.layout import PredictionFiles, converted_mesh, features_dir, predictions_dir
from jpseg.io.mesh import Mesh, ply_fields, write_ply
from jpseg.io.scannet import SceneRef
from jpseg.io.stamp import (
    STAMP_FILE,
    Stamp,
    file_record,
    mesh_counts,
    sha256,
    sidecar_records,
    weights_record,
)
from jpseg.points.data import SceneArrays, read_features
from jpseg.points.network import JointNet, load_point_network
from jpseg.points.settings import WindowSettings
from jpseg.points.window import sliding_window, window_count
from jpseg.progress import NULL, Reporter
from jpseg.provenance import Pipeline, resolve_pipeline
from jpseg.segments import over_segmentation, vote
from jpseg.stages import backproject, render
from jpseg.stages.common import SceneResults, StageResult, for_each_scene, reusable
from jpseg.stages.options import BackprojectOptions, PredictOptions, Scenes
from jpseg.weights import BUNDLED_GEOMETRY, bundled_weights

FORMAT_VERSION = (
    3  # 2: the prediction JSON holds its stamp, the PLY the input's frame; 3: a scene sample a window
)
#: A vertex whose winning class has less than this mean probability counts as low-confidence.
LOW_CONFIDENCE = 0.5


@dataclass(frozen=True)
class PointModel:
    """The point network of a run, its weights file and the pipeline that makes its inputs."""

    net: JointNet
    weights: Path
    pipeline: Pipeline
    device: torch.device
    vote: str  # the options' --vote, else what the weights record (training.inference), else vertex
    windows: WindowSettings  # the options', rotations resolved as the vote is
    geometry: JointNet | None = None  # the geometry-only network blended in (None: no blend)
    geometry_weights: Path | None = None
    geometry_share: float = 0.0

    @classmethod
    def load(cls, options: PredictOptions, reporter: Reporter = NULL) -> PointModel:
        """Load the options' point weights on their device and resolve their pipeline."""
        options.check()
        device = resolve_device(options.device)
        weights = options.weights_path()
        net, meta = load_point_network(weights, device)
        pipeline = resolve_pipeline(
            meta,
            net.config.use_image_features,
            weights,
            image_weights=options.image_weights,
            source=options.source,
            max_views=options.max_views,
            view_size=options.view_size,
            allow_mismatch=options.allow_mismatch,
            reporter=reporter,
        )
        inference = (meta.get("training") or {}).get("inference") or {}  # (training: an object, checked)
        if not isinstance(inference, dict):
            raise InputError("metadata field training.inference is not a JSON object", weights)
        vote = options.vote or inference.get("vote") or "vertex"
        turns = recorded_rotations(options, inference.get("rotations"), weights)
        windows = replace(options.windows, rotations=turns)
        share, partner = geometry_blend(options, inference.get("geometry"), weights)
        if share == 0:
            return cls(net, weights, pipeline, device, vote, windows)
        geometry, _ = load_point_network(partner, device)
        if geometry.config.use_image_features:
            problem = f"{partner} takes image features; the blend takes a geometry-only network"
            if options.geometry_weights is not None:
                raise OptionError("--geometry-weights", problem)
            raise InputError(f"training.inference.geometry: {problem}", weights)
        return cls(net, weights, pipeline, device, vote, windows, geometry, partner, share)


def recorded_rotations(options: PredictOptions, recorded: Any, weights: Path) -> int:
    """The turns of the scene: the options' --rotations, else what the weights record
    (``training.inference.rotations``, checked), else 1."""
    if recorded is not None and (isinstance(recorded, bool) or not isinstance(recorded, int) or recorded < 1):
        raise InputError(f"training.inference.rotations is not a whole number >= 1: {recorded!r}", weights)
    return options.windows.rotations or recorded or 1


def geometry_blend(options: PredictOptions, recorded: Any, weights: Path) -> tuple[float, Path]:
    """(share, weights file) of the geometry-only network blended into ``weights``' probabilities:
    the options', else what the weights record (``training.inference.geometry``: a file beside them
    and its share), else no blend (and the bundled geometry-only network, for a share given alone)."""
    if recorded is not None and not (
        isinstance(recorded, dict)
        and isinstance(recorded.get("weights"), str)
        and Path(recorded["weights"]).name == recorded["weights"]  # (a file beside the weights)
        and isinstance(recorded.get("share"), (int, float))
        and not isinstance(recorded["share"], bool)
        and 0 <= recorded["share"] <= 1
    ):
        raise InputError(
            f"training.inference.geometry is not a file name beside it and a share in 0..1: {recorded}",
            weights,
        )
    recorded = recorded or {}
    share = options.geometry_share
    if share is None:
        share = float(recorded.get("share", 0.0))
    if options.geometry_weights is not None:
        if share == 0:
            raise OptionError("--geometry-weights", "given without a blend: add --geometry-share (above 0)")
        return share, Path(options.geometry_weights)
    if "weights" in recorded:
        partner = weights.parent / recorded["weights"]
        if share > 0 and not partner.is_file():
            raise InputError(
                f"records {recorded['weights']} beside it for its blend, which is not there", weights
            )
        return share, partner
    return share, bundled_weights(BUNDLED_GEOMETRY)


def up_axis(scene: SceneRef, mesh: Mesh, options: PredictOptions, reporter: Reporter = NULL) -> str:
    """The up axis the scene is taken in: z for a ScanNet scene folder (an explicit other one or a
    scale is a usage error there), the option's where it names one, else :func:`choose_up`'s,
    said in one line."""
    if scene.folder is not None:
        if options.up == "y" or options.scale != 1.0:
            raise OptionError(
                "--up" if options.up == "y" else "--scale",
                "--up and --scale convert bare meshes; a ScanNet scene folder is in metres, z up",
            )
        return "z"
    if options.up != "auto":
        return options.up
    up, why = choose_up(mesh, options.scale)
    reporter.info(f"{scene.id}: up axis {up}: {why} (--up z or --up y to choose)")
    return up


def _converted(
    scene: SceneRef, mesh: Mesh, options: PredictOptions, root: Path, reporter: Reporter
) -> SceneRef:
    """The scene with its mesh brought to metres, z up, and wound to face into the room
    (:func:`floor_faces_down`), under the scene's output folder (vertex order unchanged). Its
    header names the source's content hash, up axis, scale and flip, so it is rewritten only when
    one of them changes (the later stages' stamps name this file)."""
    if scene.folder is not None:  # a ScanNet scene: metres, z up, wound as the renderer expects
        return scene
    v = to_metres_z_up(mesh.vertices, options.up, options.scale)
    flip = floor_faces_down(v, mesh.faces)
    if flip:
        reporter.warn(
            f"{scene.mesh_path}: its floor faces down (faces wound inside out): flipped for "
            "rendering and normals"
        )
    if options.up == "z" and options.scale == 1.0 and not flip:
        return scene
    path = converted_mesh(root, scene.id, options.up, options.scale, flip)
    comment = (
        f"converted by jpseg from sha256 {sha256(scene.mesh_path)}: up {options.up}, scale {options.scale!r}"
        + (", faces flipped" if flip else "")
        + _sidecar_note(mesh)
    )
    if not (path.is_file() and f"comment {comment}\n".encode() in _ply_header(path)):
        fields = ply_fields(v.astype(np.float32), mesh.colors)
        faces, texture = mesh.faces, mesh.texture
        if flip:  # the corners in the other order, their texture coordinates with them
            faces = faces[:, ::-1].copy()
            texture = None if texture is None else replace(texture, uv=texture.uv[:, ::-1].copy())
        write_ply(path, fields, faces, comments=(comment,), texture=texture)
    return SceneRef(scene.id, path, None)


def _sidecar_note(mesh: Mesh) -> str:
    """The converted mesh's note on the rest of its source: textured or not, and one hash of the
    files beside it that it was read from (an OBJ's MTL and images, a glTF's buffers)."""
    files = "".join(f"{f.name}:{sha256(f) if f.is_file() else 'missing'}" for f in mesh.sidecars)
    note = ", textured" if mesh.texture is not None else ""
    return note + (f", files sha256 {hashlib.sha256(files.encode()).hexdigest()}" if files else "")


def _ply_header(path: Path) -> bytes:
    with open(path, "rb") as fh:
        head = fh.read(4096)
    return head.split(b"end_header", 1)[0]


def predict_stamp(
    scene: SceneRef, mesh: Mesh, options: PredictOptions, model: PointModel, root: Path
) -> Stamp:
    """What a scene's prediction is made from (kept inside the prediction's JSON)."""
    pipeline = model.pipeline
    inputs = {"mesh": file_record(scene.mesh_path), **sidecar_records(mesh)}
    weight_records = {"points": weights_record(model.weights)}
    if pipeline.image_weights is not None:
        inputs["features"] = file_record(features_dir(root, scene.id, pipeline.source) / STAMP_FILE)
        weight_records["image"] = weights_record(pipeline.image_weights)
    windows = asdict(model.windows)
    if windows["rotations"] == 1:  # (recorded only when on: predictions made before it stay valid)
        del windows["rotations"]
    settings = {
        "windows": windows,
        "up": options.up,
        "scale": options.scale,
        "source": pipeline.source,
        "views": pipeline.views.stamp_settings() if pipeline.views else None,
    }
    if model.vote != "vertex":  # (recorded only when on: predictions made before it stay valid)
        settings["vote"] = model.vote
    if model.geometry is not None:  # (the same)
        settings["geometry_share"] = model.geometry_share
        weight_records["geometry"] = weights_record(model.geometry_weights)
    return Stamp("predict", FORMAT_VERSION, inputs, mesh_counts(mesh), settings, weight_records)


def finished_stamp(files: PredictionFiles) -> Stamp | None:
    """The stamp of a complete prediction (inside its JSON), or None."""
    if not files.complete():
        return None
    try:
        return Stamp.from_dict(json.loads(files.json.read_text("utf-8"))["stamp"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run_scenes(
    scenes: Scenes, options: PredictOptions = PredictOptions(), reporter: Reporter = NULL
) -> SceneResults:
    """Label every vertex of each selected scene (the networks loaded once)."""
    model = PointModel.load(options, reporter)
    points = functools.cache(lambda: points_model(options, reporter))
    return for_each_scene(
        scenes,
        lambda scene, root, force: run(scene, root, options, force, reporter, model, points),
        reporter,
        describe,
    )


def points_model(options: PredictOptions, reporter: Reporter = NULL) -> PointModel:
    """The network that labels point clouds when the options name no weights: the bundled
    geometry-only one (image features need faces to render)."""
    return PointModel.load(
        replace(
            options, weights=bundled_weights(BUNDLED_GEOMETRY), geometry_share=0.0, geometry_weights=None
        ),
        reporter,
    )


def describe(summary: dict[str, Any]) -> str:
    """One line of a scene's prediction."""
    return (
        f"{summary['scene_id']}: {summary['num_vertices']} vertices, {summary['windows']} windows, "
        f"{summary['uncovered_vertices']} uncovered, {sum(summary['timings'].values()):.1f} s"
    )


def run(
    scene: SceneRef,
    root: Path,
    options: PredictOptions = PredictOptions(),
    force: bool = False,
    reporter: Reporter = NULL,
    model: PointModel | None = None,
    points: Callable[[], PointModel] | None = None,
) -> StageResult:
    """Label every vertex of one scene into ``<root>/predictions/``; the result's stats are the
    JSON summary that is also written there. ``model``: the loaded network (loaded here when None);
    ``points``: the network for point clouds where ``model`` takes image features (by default
    :func:`points_model`)."""
    model = model or PointModel.load(options, reporter)
    root = Path(root)
    files = PredictionFiles.of(predictions_dir(root), scene.id)
    timings: dict[str, float] = {}
    t = time.perf_counter()
    mesh = scene.read_mesh()
    if mesh.is_point_cloud and model.net.config.use_image_features:
        if options.weights is not None:
            raise InputError(
                "has no faces: these point weights take image features, which need a triangle mesh to "
                f"render; label a point cloud with weights that take none (the bundled {BUNDLED_GEOMETRY})",
                scene.mesh_path,
            )
        model = (points or (lambda: points_model(options, reporter)))()
        reporter.info(f"{scene.id}: a point cloud (no faces): labelled by the geometry-only network")
    net, pipeline, device = model.net, model.pipeline, model.device
    up_given = options.up == "z"  # (z named by the user: a floor along y deserves a warning)
    options = replace(options, up=up_axis(scene, mesh, options, reporter))
    stamp = predict_stamp(scene, mesh, options, model, root)
    done = finished_stamp(files) if options.resume else None
    complete = files.scores.is_file() or not options.save_scores
    reuse, _ = reusable(
        stamp,
        done,
        force,
        f"{scene.id}: the finished prediction",
        "predicting again",
        reporter,
        complete,
        True,
    )
    if reuse:
        return StageResult(scene.id, files.json.parent, True, {"scene_id": scene.id, "skipped": True})
    if scene.folder is None and options.scale == 1.0:
        for w in orientation_warnings(mesh, up_given):
            reporter.warn(f"{scene.mesh_path}: {w}")
    work = _converted(scene, mesh, options, root, reporter)
    work_mesh = mesh if work is scene else work.read_mesh()
    _check_window_count(work_mesh, options, scene)
    cfg = net.config
    stages: dict[str, Any] = {}
    image = None
    if cfg.use_image_features:
        views = replace(pipeline.views, threads=0)
        stages["render"] = render.run(work, root, views, force, reporter).summary()
        timings["render"] = time.perf_counter() - t
        t = time.perf_counter()
        bp = BackprojectOptions(
            weights=pipeline.image_weights,
            source=pipeline.source,
            adapt_bn=pipeline.adapt_bn,
            device=str(device),
        )
        stages["backproject"] = backproject.run(work, root, bp, force, reporter).summary()
        folder = features_dir(root, scene.id, pipeline.source)
        image = read_features(folder / "features.npy", mesh.num_vertices, cfg.image_feature_dim)
        timings["backproject"] = time.perf_counter() - t
        stamp = predict_stamp(scene, mesh, options, model, root)  # the features are known now
        t = time.perf_counter()
    xyz = work_mesh.vertices
    arrays = SceneArrays(scene.id, xyz, surface_normals(work_mesh), np.zeros(0, np.uint8), image)
    gather = functools.partial(arrays.point_features, config=cfg)  # (the window batches' rows, made as asked)
    result = sliding_window(net, xyz, gather, model.windows, device, reporter)
    normals = arrays.normals
    del arrays, gather, image  # (the features' memory map: nothing after the windows reads it)
    timings["points"] = time.perf_counter() - t
    if model.geometry is not None:
        t = time.perf_counter()
        shape = SceneArrays(scene.id, xyz, normals, np.zeros(0, np.uint8), None)  # (no image features)
        gather = functools.partial(shape.point_features, config=model.geometry.config)
        shape_scores = sliding_window(model.geometry, xyz, gather, model.windows, device, reporter)
        result = result.blend_in(shape_scores, model.geometry_share)
        del shape, gather, shape_scores
        timings["geometry"] = time.perf_counter() - t
    index = result.labels(xyz)
    patches = None
    if model.vote == "segments":
        t = time.perf_counter()
        patches = over_segmentation(xyz, work_mesh.faces, normals)
        index = vote(result.probabilities(), patches, index)
        timings["vote"] = time.perf_counter() - t
    labels = index_to_nyu40(index)
    confidence = result.confidence(xyz, index)
    summary = {
        "scene_id": scene.id,
        "mesh": str(scene.mesh_path),
        "num_vertices": mesh.num_vertices,
        "weights": str(model.weights),
        "image_weights": str(pipeline.image_weights) if pipeline.image_weights else None,
        "network": cfg.preset,
        "inputs": {
            "normals": cfg.use_normals,
            "global_context": cfg.use_scene,
            "image_features": cfg.use_image_features,
        },
        "source": pipeline.source,
        "window_settings": model.windows.to_dict(),  # (stats add "windows", their count)
        "device": str(device),
        "up": options.up,
        "scale": options.scale,
        "vote": model.vote,
        **(
            {"geometry_blend": {"weights": str(model.geometry_weights), "share": model.geometry_share}}
            if model.geometry is not None
            else {}
        ),
        **({"segments": int(len(np.unique(patches)))} if patches is not None else {}),
        **result.stats,
        "mean_confidence": round(float(confidence.mean()), 4) if len(confidence) else None,
        "low_confidence_share": round(float((confidence < LOW_CONFIDENCE).mean()), 4)
        if len(confidence)
        else None,
        "stages": stages,
        "timings": {k: round(v, 3) for k, v in timings.items()},
        "outputs": {"txt": str(files.txt), "ply": str(files.ply), "json": str(files.json)},
        "stamp": stamp.to_dict(),
    }
    if options.save_scores:
        summary["outputs"]["scores"] = str(files.scores)
        write_npy(files.scores, result.probabilities().astype(np.float16))
    else:
        files.scores.unlink(missing_ok=True)
    # the labelled PLY keeps the input's own frame and units: the input mesh's vertices, as read
    write_prediction(files, mesh.vertices, mesh.faces, labels, summary, confidence)
    return StageResult(scene.id, files.json.parent, False, summary)


def _check_window_count(mesh: Mesh, options: PredictOptions, scene: SceneRef) -> None:
    """Refuse a scene whose extent needs more windows than ``max_windows`` (a millimetre mesh
    without ``--scale`` would otherwise run for minutes and gigabytes)."""
    count = window_count(mesh.vertices, options.windows)
    if count > options.max_windows:
        extent = mesh.vertices.max(0) - mesh.vertices.min(0)
        shown = count if count < 10**9 else f"{float(count):.3g}"
        raise InputError(
            f"the mesh is {extent[0]:.4g} x {extent[1]:.4g} units across and would need {shown} "
            f"windows (more than --max-windows {options.max_windows}): if it is in millimetres or "
            "centimetres, pass --scale 0.001 or --scale 0.01",
            scene.mesh_path,
        )
