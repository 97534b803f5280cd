"""The plain references of ``tests/helpers.py`` that the benchmarks time jpseg against agree with
the slower or more literal ones and with jpseg on small inputs, so a benchmark's "equal" column
means what the tests check."""

from __future__ import annotations

import numpy as np
import torch
from helpers import (
    brute_ball,
    dense_ball_query,
    dense_three_nn,
    loop_confusion,
    loop_plane,
    surface_cloud,
)

from jpseg.evaluate import GroundTruth, evaluate
from jpseg.io.benchmark import write_labels
from jpseg.points import ops


def test_dense_ball_query_is_the_python_loop():
    xyz = surface_cloud(300, seed=1, batch=1)
    centres = ops.gather(xyz, torch.arange(0, 300, 7)[None])
    for r, k in ((0.1, 8), (0.4, 16)):
        dense = dense_ball_query(xyz, centres, r, k)[0].numpy()
        assert np.array_equal(dense, brute_ball(xyz[0].numpy(), centres[0].numpy(), r, k))


def test_dense_three_nn_is_jpseg_s_interpolation():
    src, tgt = surface_cloud(200, seed=2, batch=1), surface_cloud(300, seed=3, batch=1)
    feats = torch.randn(1, 200, 4, generator=torch.Generator().manual_seed(0))
    idx, interpolated = dense_three_nn(tgt, src, feats)
    i, w = ops.three_nn_weights(tgt, src)
    assert torch.equal(idx, i)
    torch.testing.assert_close(interpolated, ops.interpolate(feats, i, w), rtol=1e-5, atol=1e-6)


def test_loop_confusion_counts_as_the_evaluator(tmp_path):
    rng = np.random.default_rng(0)
    ids = np.array([0, 22, 40, 41, 1, 2, 3, 5, 39])
    gt, pred = rng.choice(ids[ids <= 40], 500), rng.choice(ids, 500)
    write_labels(tmp_path / "gt.txt", gt)
    (tmp_path / "pred.txt").write_text("".join(f"{p}\n" for p in pred))
    result = evaluate([("s", tmp_path / "pred.txt", GroundTruth(tmp_path / "gt.txt"))])
    assert np.array_equal(loop_confusion([(tmp_path / "pred.txt", tmp_path / "gt.txt")]), result.confusion)


def test_loop_plane_is_the_vectorised_grid():
    from jpseg.synth.meshing import plane

    origin, eu, ev = np.array([0.5, 0.0, 0.2]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.6, 0.8])
    us, vs = np.linspace(0, 2, 5), np.linspace(0, 1, 4)
    points, faces = loop_plane(origin, eu, ev, us, vs)
    fast = plane(origin, eu, ev, us, vs)
    np.testing.assert_allclose(fast.points, points, atol=1e-12)
    assert np.array_equal(np.sort(fast.faces, 1), np.sort(faces, 1))
