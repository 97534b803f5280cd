"""Shared fixtures: tiny ScanNet-layout scenes written in the real formats."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from jpseg.io.mesh import write_ply


def grid_mesh(nx: int = 6, ny: int = 5, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat (nx x ny)-vertex grid in the z=0 plane: vertices, triangle faces, RGB colours."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(nx, dtype=np.float32) * 0.1, np.arange(ny, dtype=np.float32) * 0.1)
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny, np.float32)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int32)
    colors = rng.integers(0, 256, (nx * ny, 3), dtype=np.uint8)
    return vertices, faces, colors


def write_scannet_scene(root: Path, scene_id: str, labels: np.ndarray, seed: int = 0) -> Path:
    """A ScanNet-layout folder whose mesh has len(labels) vertices (labels: nyu40 ids, 0 = none).

    Each vertex is its own segment (ids = vertex index * 2, so they are not contiguous) and each
    labelled vertex is grouped under a raw category name that maps to its nyu40 id.
    """
    names = {1: "wall", 2: "floor", 3: "cabinet", 4: "bed", 5: "chair", 22: "ceiling", 40: "object"}
    n = len(labels)
    nx = int(np.ceil(np.sqrt(n)))
    vertices, faces, colors = grid_mesh(nx, int(np.ceil(n / nx)) + 1, seed)
    vertices, colors = vertices[:n], colors[:n]
    faces = faces[(faces < n).all(axis=1)]
    folder = root / scene_id
    folder.mkdir(parents=True)
    fields = {
        "x": vertices[:, 0],
        "y": vertices[:, 1],
        "z": vertices[:, 2],
        "red": colors[:, 0],
        "green": colors[:, 1],
        "blue": colors[:, 2],
        "alpha": np.full(n, 255, np.uint8),
    }
    write_ply(folder / f"{scene_id}_vh_clean_2.ply", fields, faces)
    write_ply(
        folder / f"{scene_id}_vh_clean_2.labels.ply", {**fields, "label": labels.astype(np.uint16)}, faces
    )
    seg_ids = np.arange(n) * 2
    (folder / f"{scene_id}_vh_clean_2.0.010000.segs.json").write_text(
        json.dumps({"params": {"kThresh": "0.01"}, "sceneId": scene_id, "segIndices": seg_ids.tolist()})
    )
    groups = [
        {"id": k, "objectId": k, "segments": [int(seg_ids[i])], "label": names[int(lab)]}
        for k, (i, lab) in enumerate((i, lab) for i, lab in enumerate(labels) if lab)
    ]
    (folder / f"{scene_id}.aggregation.json").write_text(
        json.dumps(
            {
                "sceneId": scene_id,
                "appId": "test",
                "segGroups": groups,
                "segmentsFile": f"{scene_id}_vh_clean_2.0.010000.segs.json",
            }
        )
    )
    (folder / f"{scene_id}.txt").write_text(
        "axisAlignment = 0 -1 0 1 1 0 0 2 0 0 1 0 0 0 0 1\nsceneType = Bedroom / Hotel\n"
    )
    return folder


@pytest.fixture
def scene_labels() -> np.ndarray:
    """nyu40 ids of a 30-vertex scene: benchmark classes, ignored ids (0, 22, 40)."""
    return np.array([1] * 8 + [2] * 8 + [3] * 4 + [5] * 4 + [0] * 3 + [22, 40, 4], dtype=np.int64)


@pytest.fixture(autouse=True)
def isolated_environment(monkeypatch, tmp_path):
    """Tests never read the developer's $JPSEG_OUT / $JPSEG_DATA_ROOT nor write into the checkout."""
    monkeypatch.delenv("JPSEG_OUT", raising=False)
    monkeypatch.delenv("JPSEG_DATA_ROOT", raising=False)
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="session")
def full_weights(tmp_path_factory):
    """A tiny point network that uses image features, and a small image network at 32x24; the point
    weights record that image network and 3 synthetic views at 64x48 as their pipeline."""
    import torch

    from jpseg.image.network import build_network
    from jpseg.io.stamp import sha256
    from jpseg.points.network import JointNet, preset
    from jpseg.render.options import RenderOptions
    from jpseg.train.image import ImageTrainConfig
    from jpseg.train.points import PointsTrainConfig
    from jpseg.weights import save_weights

    torch.manual_seed(0)
    folder = tmp_path_factory.mktemp("wf")
    icfg = ImageTrainConfig(image_size=[32, 24])
    save_weights(
        folder / "image.safetensors", build_network(icfg.network).state_dict(), "image", icfg.to_dict()
    )
    cfg = PointsTrainConfig(network=preset("lite", ablation="full", num_points=256, scene_points=512))
    pipeline = {
        "source": "synthetic",
        "views": RenderOptions(width=64, height=48, max_views=3).stamp_settings(),
        "image_weights": {"name": "image.safetensors", "sha256": sha256(folder / "image.safetensors")},
    }
    save_weights(
        folder / "points.safetensors",
        JointNet(cfg.network).state_dict(),
        "points",
        cfg.to_dict(),
        {"pipeline": pipeline},
    )
    return folder / "points.safetensors", folder / "image.safetensors"


def pytest_collection_modifyitems(config, items):
    """Tests marked ``cuda`` are skipped where torch sees no CUDA device."""
    import torch

    if torch.cuda.is_available():
        return
    skip = pytest.mark.skip(reason="no CUDA device")
    for item in items:
        if "cuda" in item.keywords:
            item.add_marker(skip)
