"""Image-feature dropout of the joint network's training samples (``SampleConfig.feature_dropout``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from jpseg.points import data
from jpseg.points.network import preset


def _scene(n: int = 3000) -> data.SceneArrays:
    """A 3 × 3 × 2 m box of random points, every label annotated, features all nonzero."""
    rng = np.random.default_rng(0)
    xyz = (rng.random((n, 3)) * np.array([3.0, 3.0, 2.0])).astype(np.float32)
    normals = np.tile(np.array([[0.0, 0.0, 1.0]], np.float32), (n, 1))
    labels = rng.integers(0, 20, n).astype(np.uint8)
    features = (1.0 + rng.random((n, 8))).astype(np.float16)
    return data.SceneArrays("s", xyz, normals, labels, features)


def _sample(cfg: data.SampleConfig, seed: int) -> data.Sample:
    net = preset("lite", ablation="full", num_points=512, scene_points=256, image_feature_dim=8)
    return data.make_sample(_scene(), net, cfg, np.ones(20, np.float32), np.random.default_rng(seed))


def test_dropped_samples_lose_their_image_features_only() -> None:
    cfg = data.SampleConfig(max_dropout=0.0)
    kept, dropped = _sample(cfg, 1), _sample(replace(cfg, feature_dropout=1.0), 1)
    assert (kept.feats[:, 3:] >= 1.0).all() and (kept.scene_feats[:, 3:] >= 1.0).all()
    assert (dropped.feats[:, 3:] == 0).all() and (dropped.scene_feats[:, 3:] == 0).all()
    # the same points, labels, weights and normals: only the image features are gone
    np.testing.assert_array_equal(dropped.xyz, kept.xyz)
    np.testing.assert_array_equal(dropped.weights, kept.weights)
    np.testing.assert_array_equal(dropped.feats[:, :3], kept.feats[:, :3])
    np.testing.assert_array_equal(dropped.scene_xyz, kept.scene_xyz)


def test_dropout_takes_its_share_of_samples() -> None:
    cfg = data.SampleConfig(max_dropout=0.0, feature_dropout=0.3)
    zeroed = [(_sample(cfg, seed).feats[:, 3:] == 0).all() for seed in range(200)]
    assert 0.2 < np.mean(zeroed) < 0.4  # 60 of 200 expected; binomial sd 6.5
