"""The back-projection stage: a scene's view set -> features.npy, probs.npy, counts.npy, features.json
(the kernels live in :mod:`jpseg.image.accumulate`)."""

from __future__ import annotations

import json
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree

from jpseg.classes import index_to_nyu40
from jpseg.errors import InputError
from jpseg.image.accumulate import VertexAccumulator
from jpseg.image.data import read_color, resize_color
from jpseg.image.network import network_from_weights
from jpseg.io.atomic import write_json, write_npy
from jpseg.io.benchmark import write_labels
from jpseg.io.layout import features_dir, file_stamp, predictions_2d_dir, views_dir
from jpseg.io.mesh import Mesh, write_labelled_ply
from jpseg.io.scannet import SceneRef
from jpseg.progress import NULL, Reporter
from jpseg.render.raycast import RayCaster
from jpseg.render.views import VIEWS_JSON, ViewSet, read_view_set
from jpseg.stages.render import RenderResult

FEATURES_JSON = "features.json"
OUTPUT_FILES = ("features.npy", "probs.npy", "counts.npy")


@dataclass(frozen=True)
class BackprojectOptions:
    """Settings of one back-projection (recorded in ``features.json``)."""

    source: str = "synthetic"
    labels: bool = False  # also write the 2D-only prediction (benchmark .txt + labelled PLY)
    batch_size: int = 8
    threads: int = 0  # ray-casting threads (0 = open3d's choice)


class BackprojectResult(RenderResult):
    """What one scene's back-projection did, for summaries and ``--json`` (render's result shape)."""


def open_view_set(scene: SceneRef, root: Path, source: str) -> ViewSet:
    """The scene's finished view set, or an InputError telling the user to render it."""
    folder = views_dir(root, scene.id, source)
    if not (folder / VIEWS_JSON).is_file():
        raise InputError(f"scene {scene.id} has no {source} view set: run `jpseg render {scene.folder or scene.mesh_path}"
                         f"{' --poses sfm' if source == 'sfm' else ''}` first", folder)  # fmt: skip
    return read_view_set(folder)


def network_size(meta: dict[str, Any], views: ViewSet) -> tuple[int, int]:
    """The (width, height) the network runs at: its training image size, else the views' size."""
    size = meta.get("config", {}).get("image_size")
    return (int(size[0]), int(size[1])) if size else (views.width, views.height)


def backproject_scene(scene: SceneRef, root: Path, weights: Path, options: BackprojectOptions = BackprojectOptions(),
                      device: torch.device | str = "cpu", force: bool = False,
                      reporter: Reporter = NULL) -> BackprojectResult:  # fmt: skip
    """Back-project the network's features of every view of the scene's view set onto its vertices.

    Skips the work when ``features.json`` records the same view set, weights and settings (unless
    ``force``); with ``options.labels`` the 2D-only prediction is (re)written from ``probs.npy``."""
    views = open_view_set(scene, root, options.source)
    out = features_dir(root, scene.id, options.source)
    weights = Path(weights)
    settings = {"views": str(Path(views.dir).resolve()), "views_json": file_stamp(views.dir / VIEWS_JSON),
                "weights": str(Path(weights).resolve()), "weights_file": file_stamp(weights) if weights.is_file() else None,
                "batch_size": options.batch_size}  # fmt: skip
    mesh = scene.read_mesh()
    if mesh.is_point_cloud:
        raise InputError("has no faces: back-projection needs a triangle mesh", scene.mesh_path)
    expected = views.meta.get("num_vertices")
    if expected is not None and int(expected) != mesh.num_vertices:
        raise InputError(f"the view set was rendered from a mesh with {expected} vertices, this one has "
                         f"{mesh.num_vertices}: run `jpseg render --force`", views.dir)  # fmt: skip
    done = _finished(out, settings)
    if done is not None and not force:
        stats = done["stats"]
        if options.labels:
            stats = {**stats, **_write_prediction(scene, root, mesh, np.load(out / "probs.npy"),
                                                  np.load(out / "counts.npy"))}  # fmt: skip
        return BackprojectResult(scene.id, out, True, stats)
    model, meta = network_from_weights(weights, device)
    model = model.to(memory_format=torch.channels_last)  # features come out (h, w, C) in memory
    start = time.perf_counter()
    size = network_size(meta, views)
    acc = VertexAccumulator(
        mesh.num_vertices, mesh.faces, model.config.feature_channels, model.config.num_classes
    )
    caster = RayCaster(mesh.vertices, mesh.faces, nthreads=options.threads)
    names = views.names
    batches = [names[i : i + options.batch_size] for i in range(0, len(names), options.batch_size)]
    timing = {"cast_and_load": 0.0, "network": 0.0, "accumulate": 0.0}

    def prepare(batch: list[str]) -> tuple[torch.Tensor, list[Any], float]:
        t = time.perf_counter()
        images = np.stack([resize_color(read_color(views.color_path(n)), size) for n in batch])
        hits = [caster.cast(views.intrinsic, views.pose(n), views.width, views.height) for n in batch]
        return torch.from_numpy(images).permute(0, 3, 1, 2).contiguous(), hits, time.perf_counter() - t

    seen_per_view = []
    # the next batch's rays are cast (open3d releases the GIL) while the network runs on this one
    with ThreadPoolExecutor(max_workers=1) as pool, torch.inference_mode(), \
            reporter.task(f"back-projecting {scene.id}", total=len(names)) as advance:  # fmt: skip
        pending: Future | None = pool.submit(prepare, batches[0]) if batches else None
        for i in range(len(batches)):
            images, hits, t_prep = pending.result()
            pending = pool.submit(prepare, batches[i + 1]) if i + 1 < len(batches) else None
            timing["cast_and_load"] += t_prep
            t = time.perf_counter()
            feats, logits = model(images.to(device, memory_format=torch.channels_last))
            probs = logits.float().softmax(dim=1).cpu()
            feats = feats.float().cpu()
            timing["network"] += time.perf_counter() - t
            t = time.perf_counter()
            for b, h in enumerate(hits):
                seen_per_view.append(acc.add(h.triangle, h.bary, feats[b], probs[b]))
            timing["accumulate"] += time.perf_counter() - t
            advance(len(hits))
    features, probs_v, counts = acc.result()
    write_npy(out / "features.npy", features)
    write_npy(out / "probs.npy", probs_v)
    write_npy(out / "counts.npy", counts)
    seen = int((counts > 0).sum())
    stats = {
        "views": len(names), "num_vertices": mesh.num_vertices, "seen_vertices": seen,
        "coverage": seen / max(mesh.num_vertices, 1), "network_size": list(size),
        "view_size": [views.width, views.height], "feature_channels": int(features.shape[1]),
        "mean_vertices_per_view": float(np.mean(seen_per_view)) if seen_per_view else 0.0,
        "seconds": time.perf_counter() - start, "seconds_by_part": timing, "device": str(device),
    }  # fmt: skip
    write_json(out / FEATURES_JSON, {"scene_id": scene.id, "source": options.source, "mesh": str(scene.mesh_path),
                                     "settings": settings, "options": asdict(options), "stats": stats})  # fmt: skip
    if options.labels:
        stats.update(_write_prediction(scene, root, mesh, probs_v, counts))
    return BackprojectResult(scene.id, out, False, stats)


def _finished(out: Path, settings: dict[str, Any]) -> dict[str, Any] | None:
    """The recorded ``features.json`` if it matches ``settings`` and every output exists."""
    path = out / FEATURES_JSON
    if not path.is_file() or not all((out / f).is_file() for f in OUTPUT_FILES):
        return None
    try:
        meta = json.loads(path.read_text("utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    return meta if meta.get("settings") == settings else None


def labels_from_probs(vertices: np.ndarray, probs: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """The 2D-only labels (nyu40 ids): argmax of the averaged probabilities where a view saw the
    vertex, else the label of the nearest seen vertex (all 0 when no vertex was seen)."""
    seen = counts > 0
    if not seen.any():
        return np.zeros(len(vertices), dtype=np.int32)
    index = np.asarray(probs, np.float32).argmax(axis=1)
    if not seen.all():
        _, nearest = cKDTree(vertices[seen]).query(vertices[~seen])
        index[~seen] = index[seen][nearest]
    return index_to_nyu40(index).astype(np.int32)


def _write_prediction(scene: SceneRef, root: Path, mesh: Mesh, probs: np.ndarray,
                      counts: np.ndarray) -> dict[str, Any]:  # fmt: skip
    labels = labels_from_probs(mesh.vertices, probs, counts)
    folder = predictions_2d_dir(root)
    write_labels(folder / f"{scene.id}.txt", labels)
    write_labelled_ply(folder / f"{scene.id}_labels.ply", mesh.vertices, mesh.faces, labels)
    return {"prediction": str(folder / f"{scene.id}.txt")}
