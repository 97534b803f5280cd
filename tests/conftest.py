"""Shared fixtures (the shared helpers and references are in helpers.py), and the state every test
starts from."""

from __future__ import annotations

import random

import numpy as np
import pytest


@pytest.fixture
def scene_labels() -> np.ndarray:
    """nyu40 ids of a 30-vertex scene: benchmark classes, ignored ids (0, 22, 40)."""
    return np.array([1] * 8 + [2] * 8 + [3] * 4 + [5] * 4 + [0] * 3 + [22, 40, 4], dtype=np.int64)


@pytest.fixture(autouse=True)
def same_start_state():
    """Every test starts from the same process state, whatever ran before it: the global RNGs
    (Python's, numpy's, torch's) seeded alike, torch's thread count and default dtype as at the
    session's start, the stamps' hash cache empty; what a test changes there is undone after it."""
    import torch

    from jpseg.io import stamp

    threads, dtype = torch.get_num_threads(), torch.get_default_dtype()
    random.seed(0)
    np.random.seed(0)
    torch.manual_seed(0)
    stamp._hash_cache.clear()
    yield
    torch.set_num_threads(threads)
    torch.set_default_dtype(dtype)
    stamp._hash_cache.clear()


@pytest.fixture(autouse=True)
def isolated_environment(monkeypatch, tmp_path):
    """Tests never read the developer's $JPSEG_OUT / $JPSEG_DATA_ROOT nor write into the checkout."""
    monkeypatch.delenv("JPSEG_OUT", raising=False)
    monkeypatch.delenv("JPSEG_DATA_ROOT", raising=False)
    monkeypatch.chdir(tmp_path)


@pytest.fixture(scope="session")
def geometry_weights(tmp_path_factory):
    """A tiny random point network that takes no image features (``global``: xyz, normals and the
    scene encoder), so that predict runs in seconds."""
    import torch

    from jpseg.points.network import JointNet, preset
    from jpseg.train.points import PointsTrainConfig
    from jpseg.weights import save_weights

    torch.manual_seed(0)
    cfg = PointsTrainConfig(network=preset("lite", ablation="global", num_points=256, scene_points=512))
    path = tmp_path_factory.mktemp("w") / "points.safetensors"
    save_weights(path, JointNet(cfg.network).state_dict(), "points", cfg.to_dict())
    return path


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
