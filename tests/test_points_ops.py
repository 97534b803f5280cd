"""Point ops against hand-computed values and brute-force references (CPU native and torch paths,
and CUDA when present)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import brute_ball, brute_fps, surface_cloud

from jpseg.points import ops

DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


def test_fps_hand_made_order():
    # points on a line at 0, 1, 2, 3, 10: from 0 the farthest is 10, then 3 (d 3 to 0, 7 to 10)... hand order
    xs = torch.tensor([[0.0, 1.0, 2.0, 3.0, 10.0, 6.0]])
    xyz = torch.stack([xs, torch.zeros_like(xs), torch.zeros_like(xs)], dim=-1)
    # from index 0 (x=0): 10 (idx 4), then min-dist maxima: x=6 → d=min(6,4)=4; x=3 → 3; pick 6 (idx 5),
    # then x=3 (d=3 to 0 / 3 to 6) idx 3, then x=1 or x=2 (both 1 away): lowest index wins on torch → 1
    expected = [0, 4, 5, 3, 1, 2]
    for backend in ("native", "torch"):
        got = ops.farthest_point_sample(xyz, 6, start=0, backend=backend)[0].tolist()
        assert got[:4] == expected[:4], backend
        assert sorted(got[4:]) == [1, 2]
    assert ops.farthest_point_sample(xyz, 6, start=0, backend="torch")[0].tolist() == expected


@pytest.mark.parametrize("n,m", [(2048, 256), (300, 64), (64, 16)])
def test_fps_paths_agree_and_are_exact(n, m):
    xyz = surface_cloud(n, seed=n)
    native = ops.farthest_point_sample(xyz, m)
    torch_path = ops.farthest_point_sample(xyz, m, backend="torch")
    assert torch.equal(native, torch_path)
    for b in range(xyz.shape[0]):
        assert int(native[b, 0]) == ops.fps_start(xyz[b].numpy())
        assert native[b].tolist() == brute_fps(xyz[b].double().numpy(), m, int(native[b, 0]))
    # deterministic: same input, same output
    assert torch.equal(native, ops.farthest_point_sample(xyz, m))


def test_fps_more_samples_than_points_cycles():
    xyz = surface_cloud(10, seed=1, batch=1)
    idx = ops.farthest_point_sample(xyz, 25)
    assert idx.shape == (1, 25)
    assert sorted(idx[0, :10].tolist()) == list(range(10))
    assert idx[0, 10:20].tolist() == idx[0, :10].tolist()


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("radius,k", [(0.1, 8), (0.3, 32), (5.0, 16)])
def test_ball_query_equals_brute_force(device, radius, k):
    xyz = surface_cloud(600, seed=3)
    centres = xyz[:, ::7] + 0.01
    ref = np.stack([brute_ball(xyz[b].numpy(), centres[b].numpy(), radius, k) for b in range(2)])
    for backend in ("native", "torch") if device == "cpu" else ("torch",):
        got = ops.ball_query(xyz.to(device), centres.to(device), radius, k, backend=backend)
        np.testing.assert_array_equal(got.cpu().numpy(), ref, err_msg=backend)


def test_ball_query_of_no_points_is_index_zero_on_both_paths():
    centres = torch.rand(2, 4, 3)
    for backend in ("native", "torch"):
        assert (
            ops.ball_query(torch.zeros(2, 0, 3), centres, 0.5, 3, backend=backend).tolist()
            == [[[0] * 3] * 4] * 2
        )


def test_ball_query_empty_ball_pads_with_zero():
    xyz = torch.zeros(1, 5, 3)
    far = torch.full((1, 1, 3), 9.0)
    assert ops.ball_query(xyz, far, 0.5, 4).tolist() == [[[0, 0, 0, 0]]]
    assert ops.ball_query(xyz, far, 0.5, 4, backend="torch").tolist() == [[[0, 0, 0, 0]]]


@pytest.mark.parametrize("device", DEVICES)
def test_knn_and_three_nn_equal_brute_force(device):
    src = surface_cloud(500, seed=5).to(device)
    tgt = surface_cloud(700, seed=6).to(device)
    d2 = ((tgt[:, :, None, :].double() - src[:, None, :, :].double()) ** 2).sum(-1)
    ref_d, ref_i = torch.sort(d2, dim=-1)
    for backend in ("native", "torch") if device == "cpu" else ("torch",):
        idx, dist = ops.knn(src, tgt, 3, backend=backend)
        assert torch.equal(idx, ref_i[..., :3]), backend
        torch.testing.assert_close(dist.double(), ref_d[..., :3], rtol=1e-5, atol=1e-9)
    i_n, w_n = ops.three_nn_weights(tgt.cpu(), src.cpu(), backend="native")
    i_t, w_t = ops.three_nn_weights(tgt, src, backend="torch")
    assert torch.equal(i_n, i_t.cpu()) and torch.equal(w_n, w_t.cpu())
    inv = 1.0 / ref_d[..., :3]
    torch.testing.assert_close(w_t.double(), inv / inv.sum(-1, keepdim=True), rtol=1e-4, atol=1e-6)


def test_a_shared_source_cloud_equals_its_copies():
    src = surface_cloud(300, seed=8, batch=1)
    tgt = surface_cloud(400, seed=9, batch=3)
    feats = torch.randn(1, 300, 4)
    copies, feat_copies = src.expand(3, -1, -1), feats.expand(3, -1, -1)
    for backend in ("native", "torch"):
        shared = ops.three_nn_weights(tgt, src, backend=backend)
        each = ops.three_nn_weights(tgt, copies, backend=backend)
        assert torch.equal(shared[0], each[0]) and torch.equal(shared[1], each[1]), backend
    idx, w = shared
    assert torch.equal(ops.interpolate(feats, idx, w), ops.interpolate(feat_copies, idx, w))
    assert torch.equal(ops.gather(feats, idx), ops.gather(feat_copies, idx))
    with pytest.raises(ValueError, match="clouds"):
        ops.knn(copies[:2], tgt, 3)
    with pytest.raises(ValueError, match="indices of 3 clouds into 2 clouds"):
        ops.gather(feat_copies[:2], idx)


def test_interpolation_exact_hits_copy_the_source():
    src = surface_cloud(200, seed=7)
    feats = torch.randn(2, 200, 5, dtype=torch.float64)
    tgt = torch.cat([src[:, :50], src[:, :30] + 0.013], dim=1)  # first 50 coincide with sources
    for backend in ("native", "torch"):
        idx, w = ops.three_nn_weights(tgt, src, backend=backend)
        out = ops.interpolate(feats, idx, w)
        assert torch.equal(out[:, :50], feats[:, :50]), backend
        # the others are a convex combination: hand-check one point
        j, ww = idx[0, 60], w[0, 60].double()
        torch.testing.assert_close(out[0, 60], (feats[0, j] * ww[:, None]).sum(0))


def test_interpolation_with_fewer_than_three_sources():
    src = torch.tensor([[[0.0, 0, 0], [1.0, 0, 0]]])
    tgt = torch.tensor([[[0.25, 0, 0]]])
    idx, w = ops.three_nn_weights(tgt, src)
    feats = torch.tensor([[[1.0], [5.0]]])
    # weights ∝ 1/0.0625 and 1/0.5625 → 0.9 and 0.1
    torch.testing.assert_close(ops.interpolate(feats, idx, w), torch.tensor([[[0.9 * 1 + 0.1 * 5]]]))


def test_gather_is_differentiable():
    vals = torch.randn(2, 6, 3, requires_grad=True)
    idx = torch.tensor([[[0, 0], [5, 1]], [[2, 2], [2, 3]]])
    out = ops.gather(vals, idx)
    assert out.shape == (2, 2, 2, 3)
    assert torch.equal(out[1, 1, 0], vals[1, 2])
    out.sum().backward()
    assert vals.grad[0, 0].tolist() == [2.0, 2.0, 2.0] and vals.grad[1, 2].tolist() == [3.0, 3.0, 3.0]


@pytest.mark.parametrize("shape", ["surface", "flat", "repeats", "outside", "few"])
def test_native_knn_is_the_float32_brute_force_with_lower_indices_first_among_ties(shape):
    """The grid search against every distance by the shared float32 formula, sorted by (distance,
    index): clouds with exact ties (repeated points), flat clouds (one cell thick), queries far
    outside the cloud, and clouds of fewer points than the grid has cells."""
    g = torch.Generator().manual_seed(3)
    src = surface_cloud(400, seed=11)
    tgt = surface_cloud(300, seed=12)
    if shape == "flat":
        src[..., 2] = 0.5
    elif shape == "repeats":
        src = torch.cat([src[:, :150], src[:, :150], src[:, 150:250]], dim=1)[
            :, torch.randperm(400, generator=g)
        ]
    elif shape == "outside":
        tgt = tgt * 4 + 3
    elif shape == "few":
        src = src[:, :4]
    d2 = ops._sq_dist(tgt[:, :, None, :], src[:, None, :, :]).numpy()
    for b in range(2):
        idx, dist = ops.knn(src[b : b + 1], tgt[b : b + 1], 3, backend="native")
        for m in range(0, 300, 7):
            order = np.lexsort((np.arange(src.shape[1]), d2[b, m]))[:3]  # by distance, then index
            assert idx[0, m].tolist() == order.tolist(), (b, m)
            assert dist[0, m].tolist() == d2[b, m, order].tolist()
    shared, _ = ops.knn(src[:1], tgt, 3, backend="native")  # one cloud for both query clouds
    assert torch.equal(shared[1], ops.knn(src[:1], tgt[1:], 3, backend="native")[0][0])
