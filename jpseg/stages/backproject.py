"""The back-projection stage: a scene's view set -> features.npy, probs.npy, counts.npy, features.json
(the kernels live in :mod:`jpseg.image.accumulate`)."""

from __future__ import annotations

import json
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from jpseg.classes import index_to_nyu40
from jpseg.device import resolve_device
from jpseg.errors import InputError
from jpseg.geometry import fill_uncovered
from jpseg.image.accumulate import VertexAccumulator, vertex_passes
from jpseg.image.data import read_color, resize_color
from jpseg.image.network import adapt_batchnorm, network_from_weights
from jpseg.io.atomic import npy_rows, write_json
from jpseg.io.benchmark import write_prediction
from jpseg.io.layout import (
    FEATURE_FILES,
    FEATURES_JSON,
    VIEWS_JSON,
    PredictionFiles,
    features_dir,
    predictions_2d_dir,
    views_dir,
)
from jpseg.io.mesh import Mesh
from jpseg.io.scannet import SceneRef
from jpseg.io.stamp import (
    STAMP_FILE,
    Stamp,
    file_record,
    made_from_mesh,
    mesh_counts,
    read_stamp,
    weights_record,
)
from jpseg.progress import NULL, Reporter
from jpseg.render.raycast import RayCaster
from jpseg.render.views import ViewSet, read_view_set
from jpseg.stages.common import SceneResults, StageResult, for_each_scene, reusable
from jpseg.stages.options import BackprojectOptions, Scenes

FORMAT_VERSION = 2  # 2: stamp.json (inputs, views, image weights) replaces features.json's settings


def open_view_set(scene: SceneRef, root: Path, source: str) -> tuple[ViewSet, Stamp]:
    """The scene's finished view set and its stamp, or an InputError telling the user to render it."""
    folder = views_dir(root, scene.id, source)
    stamp = read_stamp(folder)
    if stamp is None or not (folder / VIEWS_JSON).is_file():
        raise InputError(
            f"scene {scene.id} has no finished {source} view set: run `jpseg render "
            f"{scene.folder or scene.mesh_path} --source {source}` first",
            folder,
        )
    return read_view_set(folder), stamp


def network_size(meta: dict[str, Any], views: ViewSet) -> tuple[int, int]:
    """The (width, height) the network runs at: its training image size, else the views' size."""
    size = meta.get("config", {}).get("image_size")
    return (int(size[0]), int(size[1])) if size else (views.width, views.height)


def backproject_stamp(
    scene: SceneRef, mesh: Mesh, views: ViewSet, views_stamp: Stamp, weights: Path, adapt_bn: bool = False
) -> Stamp:
    """What the features of ``scene`` from ``views`` and the image network ``weights`` (its
    BatchNorms adapted to the views with ``adapt_bn``) are made from."""
    settings = {"source": views.source, "views": views_stamp.settings}
    if adapt_bn:  # (recorded only when on: features made before the option existed stay valid)
        settings["adapt_bn"] = True
    return Stamp(
        "backproject",
        FORMAT_VERSION,
        inputs={"mesh": file_record(scene.mesh_path), "views": file_record(views.dir / STAMP_FILE)},
        mesh=mesh_counts(mesh),
        settings=settings,
        weights={"image": weights_record(weights)},
    )


def run_scenes(
    scenes: Scenes, options: BackprojectOptions = BackprojectOptions(), reporter: Reporter = NULL
) -> SceneResults:
    """Back-project the image network's features onto each selected scene."""
    options.check()
    options = replace(options, device=str(resolve_device(options.device)))  # (once, not per scene)
    return for_each_scene(
        scenes, lambda scene, root, force: run(scene, root, options, force, reporter), reporter
    )


def run(
    scene: SceneRef,
    root: Path,
    options: BackprojectOptions = BackprojectOptions(),
    force: bool = False,
    reporter: Reporter = NULL,
) -> StageResult:
    """Back-project the image network's features of every view of the scene's view set onto its
    vertices. Reuses finished features only when their stamp matches (unless ``force``); with
    ``options.labels`` the 2D-only prediction is (re)written from ``probs.npy``."""
    options.check()
    weights = options.weights_path()
    views, views_stamp = open_view_set(scene, root, options.source)
    out = features_dir(root, scene.id, options.source)
    mesh = scene.read_mesh()
    if mesh.is_point_cloud:
        raise InputError("has no faces: back-projection needs a triangle mesh", scene.mesh_path)
    if not made_from_mesh(views_stamp, scene.mesh_path, mesh):
        raise InputError(
            f"the {options.source} views were made from another mesh than "
            f"{scene.mesh_path.resolve()} as it is now: run `jpseg render` again",
            views.dir,
        )
    stamp = backproject_stamp(scene, mesh, views, views_stamp, weights, options.adapt_bn)
    complete = all((out / f).is_file() for f in (*FEATURE_FILES, FEATURES_JSON))
    reuse, redone = reusable(
        stamp,
        read_stamp(out),
        force,
        f"{scene.id}: {options.source} features",
        "back-projecting again",
        reporter,
        complete,
    )
    if reuse:
        stats = json.loads((out / FEATURES_JSON).read_text("utf-8"))["stats"]
        if options.labels:
            stats = {
                **stats,
                **_write_prediction(
                    scene, root, mesh, np.load(out / "probs.npy"), np.load(out / "counts.npy")
                ),
            }
        return StageResult(scene.id, out, True, stats)
    (out / STAMP_FILE).unlink(missing_ok=True)
    device = resolve_device(options.device)
    model, meta = network_from_weights(weights, device)
    model = model.to(memory_format=torch.channels_last)  # features come out (h, w, C) in memory
    start = time.perf_counter()
    size = network_size(meta, views)
    channels, classes = model.config.feature_channels, model.config.num_classes
    caster = RayCaster(mesh.vertices, mesh.faces, nthreads=options.threads)
    names = views.names
    batches = [names[i : i + options.batch_size] for i in range(0, len(names), options.batch_size)]
    timing = {"cast_and_load": 0.0, "network": 0.0, "accumulate": 0.0}

    def load(batch: list[str]) -> torch.Tensor:
        images = np.stack([resize_color(read_color(views.color_path(n)), size) for n in batch])
        return torch.from_numpy(images).permute(0, 3, 1, 2).contiguous()

    def prepare(batch: list[str], images: bool) -> tuple[torch.Tensor | None, list[Any], float]:
        t = time.perf_counter()
        hits = [caster.cast(views.intrinsic, views.pose(n), views.width, views.height) for n in batch]
        return load(batch) if images else None, hits, time.perf_counter() - t

    if options.adapt_bn:
        t = time.perf_counter()
        adapt_batchnorm(model, (load(b).to(device, memory_format=torch.channels_last) for b in batches))
        timing["adapt_bn"] = time.perf_counter() - t

    # A mesh too large for one pass's sums is summed range by range of its vertices: every pass
    # casts the rays again, the network runs once (its outputs kept for the later passes).
    passes = vertex_passes(mesh.num_vertices, channels + classes)
    kept: list[tuple[torch.Tensor, torch.Tensor]] = []
    seen_per_view = np.zeros(len(names), np.int64)
    with (
        ThreadPoolExecutor(max_workers=1) as pool,
        torch.inference_mode(),
        reporter.task(f"back-projecting {scene.id}", total=len(names) * len(passes)) as advance,
        npy_rows(out / "features.npy", (mesh.num_vertices, channels), np.float16) as write_features,
        npy_rows(out / "probs.npy", (mesh.num_vertices, classes), np.float16) as write_probs,
        npy_rows(out / "counts.npy", (mesh.num_vertices,), np.int32) as write_counts,
    ):
        for p, (lo, hi) in enumerate(passes):
            acc = VertexAccumulator(mesh.num_vertices, caster.faces, channels, classes, lo, hi)
            # the next batch's rays are cast (open3d releases the GIL) while this one is summed
            pending: Future | None = pool.submit(prepare, batches[0], p == 0) if batches else None
            view = 0
            for i in range(len(batches)):
                images, hits, t_prep = pending.result()
                pending = pool.submit(prepare, batches[i + 1], p == 0) if i + 1 < len(batches) else None
                timing["cast_and_load"] += t_prep
                t = time.perf_counter()
                if p == 0:
                    feats, logits = model(images.to(device, memory_format=torch.channels_last))
                    probs = logits.float().softmax(dim=1).cpu()
                    feats = feats.float().cpu()
                    if len(passes) > 1:
                        kept.append((feats, probs))
                else:
                    feats, probs = kept[i]
                timing["network"] += time.perf_counter() - t
                t = time.perf_counter()
                for b, h in enumerate(hits):
                    seen_per_view[view] += acc.add(h.triangle, h.bary, feats[b], probs[b])
                    view += 1
                timing["accumulate"] += time.perf_counter() - t
                advance(len(hits))
            features, probs_v, counts = acc.result()
            write_features(lo, features)
            write_probs(lo, probs_v)
            write_counts(lo, counts)
            del acc, features, probs_v
    counts = np.load(out / "counts.npy")
    seen = int((counts > 0).sum())
    stats = {
        "views": len(names),
        "num_vertices": mesh.num_vertices,
        "seen_vertices": seen,
        "coverage": seen / max(mesh.num_vertices, 1),
        "network_size": list(size),
        "view_size": [views.width, views.height],
        "feature_channels": channels,
        "mean_vertices_per_view": float(np.mean(seen_per_view)) if len(names) else 0.0,
        "seconds": time.perf_counter() - start,
        "seconds_by_part": timing,
        "device": str(device),
    }
    if len(passes) > 1:  # (recorded in the features' JSON too)
        stats["vertex_passes"] = len(passes)
    write_json(
        out / FEATURES_JSON,
        {"scene_id": scene.id, "source": options.source, "mesh": str(scene.mesh_path), "stats": stats},
    )
    stamp.write(out)
    if options.labels:
        stats.update(_write_prediction(scene, root, mesh, np.load(out / "probs.npy"), counts))
    return StageResult(scene.id, out, False, stats, redone)


def labels_from_probs(vertices: np.ndarray, probs: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The 2D-only labels (nyu40 ids): argmax of the averaged probabilities where a view saw the
    vertex, else the label of the nearest seen vertex (all 0 when no vertex was seen)."""
    seen = counts > 0
    if not seen.any():
        return np.zeros(len(vertices), dtype=np.int32)
    index = fill_uncovered(vertices, np.asarray(probs, np.float32).argmax(axis=1), seen)
    return index_to_nyu40(index).astype(np.int32)


def _write_prediction(
    scene: SceneRef, root: Path, mesh: Mesh, probs: np.ndarray, counts: np.ndarray
) -> dict[str, Any]:
    files = PredictionFiles.of(predictions_2d_dir(root), scene.id)
    write_prediction(files, mesh.vertices, mesh.faces, labels_from_probs(mesh.vertices, probs, counts))
    return {"prediction": str(files.txt)}
