"""Layers and the joint network: shapes, exactness of the folded first layers against a plain
concatenate-then-MLP reference, gradients, presets and parameter counts."""

from __future__ import annotations

import copy

import pytest
import torch
from helpers import network_inputs, surface_cloud, tiny
from torch import nn

from jpseg.points import ops
from jpseg.points.layers import FeaturePropagation, SetAbstraction
from jpseg.points.network import (
    ABLATIONS,
    JointNet,
    JointNetConfig,
    LevelConfig,
    flop_count,
    parameter_counts,
    preset,
)


def _randomise_bn(module: nn.Module) -> None:
    g = torch.Generator().manual_seed(1)
    for m in module.modules():
        if isinstance(m, nn.BatchNorm1d):
            m.running_mean.copy_(torch.randn(m.num_features, generator=g) * 0.1)
            m.running_var.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.weight.data.copy_(torch.rand(m.num_features, generator=g) + 0.5)
            m.bias.data.copy_(torch.randn(m.num_features, generator=g) * 0.1)


def test_set_abstraction_equals_concatenate_then_mlp():
    sa = SetAbstraction(64, 0.4, 16, 7, (12, 10)).eval()
    _randomise_bn(sa)
    xyz = surface_cloud(400, 2)
    feats = torch.randn(2, 400, 7, requires_grad=True)
    centres, out = sa(xyz, feats)
    assert centres.shape == (2, 64, 3) and out.shape == (2, 64, 10)
    # reference: PointNet++ as written — gather, concatenate [offset, feature], full MLP, max
    idx = ops.farthest_point_sample(xyz, 64)
    c = ops.gather(xyz, idx)
    assert torch.equal(c, centres)
    group = ops.ball_query(xyz, c, 0.4, 16)
    x = torch.cat([ops.gather(xyz, group) - c.unsqueeze(2), ops.gather(feats, group)], dim=-1)
    w0 = torch.cat([sa.first_xyz.weight, sa.first_feat.weight], dim=1)
    h = torch.relu(sa.first_norm(torch.nn.functional.linear(x, w0, sa.first_xyz.bias).reshape(-1, 12))).view(
        2, 64, 16, 12
    )
    lin, bn = sa.mlp.linears[0], sa.mlp.norms[0]
    h = torch.relu(bn(lin(h).reshape(-1, 10))).view(2, 64, 16, 10).amax(2)
    torch.testing.assert_close(out, h, rtol=1e-5, atol=1e-5)
    # the in-place accumulation of the offsets' part keeps the gradients of the reference
    cot = torch.randn_like(out)
    g_out = torch.autograd.grad((out * cot).sum(), [feats, sa.first_xyz.weight, sa.first_xyz.bias])
    g_ref = torch.autograd.grad((h * cot).sum(), [feats, sa.first_xyz.weight, sa.first_xyz.bias])
    for a, b in zip(g_out, g_ref, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize(
    ("mlp", "momentum", "channels"), [((12, 10), 0.3, 7), ((12,), None, 7), ((12, 10), 0.1, 0)]
)
def test_set_abstraction_in_training_equals_the_plain_layers_in_float64(mlp, momentum, channels):
    """The fused training steps (the first layer with its BN and ReLU, the last BN → ReLU → max)
    against plain layers (concatenate, linear, nn.BatchNorm1d, relu, max with indices): the same
    outputs, running statistics and batch counts, and gradients to float64 rounding. Ball queries
    pad short groups with repeats, so the groups hold tied maxima and table rows read many times."""
    torch.manual_seed(0)
    sa = SetAbstraction(64, 0.4, 16, channels, mlp).double().train()
    _randomise_bn(sa)
    for m in sa.modules():
        if isinstance(m, nn.BatchNorm1d):
            m.momentum = momentum
    ref_sa = copy.deepcopy(sa)
    xyz = surface_cloud(400, 2).double()
    feats = torch.randn(2, 400, channels, dtype=torch.float64, requires_grad=True)
    index = sa.index(xyz)
    assert (index[1][..., 1:] == index[1][..., :1]).any()  # repeats: ties in the max
    out = sa(xyz, feats if channels else None, index)[1]
    x = ops.gather(xyz, index[1]) - index[0].unsqueeze(2)
    w0 = ref_sa.first_xyz.weight
    if channels:
        x = torch.cat([x, ops.gather(feats, index[1])], dim=-1)
        w0 = torch.cat([w0, ref_sa.first_feat.weight], dim=1)
    h = torch.nn.functional.linear(x, w0, ref_sa.first_xyz.bias)
    for lin, bn in zip([None, *ref_sa.mlp.linears], [ref_sa.first_norm, *ref_sa.mlp.norms], strict=True):
        h = h if lin is None else lin(h)
        h = torch.relu(bn(h.reshape(-1, h.shape[-1]))).view(*h.shape)
    ref = h.max(dim=2).values
    torch.testing.assert_close(out, ref, rtol=1e-12, atol=1e-12)  # (the folded first layer rounds apart)
    for a, b in zip(sa.buffers(), ref_sa.buffers(), strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
    assert all(int(m.num_batches_tracked) == 1 for m in sa.modules() if isinstance(m, nn.BatchNorm1d))
    cot = torch.randn_like(out)
    inputs = [feats] if channels else []
    g_out = torch.autograd.grad((out * cot).sum(), [*inputs, *sa.parameters()])
    g_ref = torch.autograd.grad((ref * cot).sum(), [*inputs, *ref_sa.parameters()])
    for a, b in zip(g_out, g_ref, strict=True):  # (the first layer's bias: zero up to rounding)
        torch.testing.assert_close(a, b, rtol=1e-9, atol=max(1e-9 * float(b.abs().max()), 1e-12))


@pytest.mark.parametrize("bf16", [False, True])
def test_feature_propagation_equals_interpolate_then_concatenate(bf16):
    torch.manual_seed(0)  # (bf16's agreement bound holds for these inputs, not whatever ran before)
    fp = FeaturePropagation((6, 4, 3), (8, 5)).eval()
    _randomise_bn(fp)
    tgt, src1, src2 = surface_cloud(300, 3), surface_cloud(50, 4), surface_cloud(80, 5, batch=1)
    f1, f2, skip = (
        torch.randn(2, 50, 6, requires_grad=True),
        torch.randn(1, 80, 4, requires_grad=True),
        torch.randn(2, 300, 3, requires_grad=True),
    )
    w1, w2 = ops.three_nn_weights(tgt, src1), ops.three_nn_weights(tgt, src2)  # src2: shared, batch 1
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
        out = fp([(f1, w1), (f2, w2), (skip, None)])
    assert out.shape == (2, 300, 5)
    # reference in float32: interpolate, concatenate, one linear map, BN, ReLU, MLP
    x = torch.cat([ops.interpolate(f1, *w1), ops.interpolate(f2, *w2), skip], dim=-1)
    w0 = torch.cat([lin.weight for lin in fp.first], dim=1)
    h = torch.relu(fp.first_norm(torch.nn.functional.linear(x, w0, fp.first[0].bias).reshape(-1, 8)))
    h = torch.relu(fp.mlp.norms[0](fp.mlp.linears[0](h))).view(2, 300, 5)
    # the in-place accumulation keeps the reference's gradients (bfloat16: up to its rounding)
    cot = torch.randn_like(h)
    params = [f1, f2, skip, *(lin.weight for lin in fp.first), fp.first[0].bias]
    pairs = [(out.float(), h)] + list(
        zip(
            torch.autograd.grad((out.float() * cot).sum(), params),
            torch.autograd.grad((h * cot).sum(), params),
            strict=True,
        )
    )
    for a, b in pairs:
        if bf16:
            assert torch.nn.functional.cosine_similarity(a.float().ravel(), b.ravel(), dim=0) > 0.995
        else:
            torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("ablation", list(ABLATIONS))
def test_every_ablation_runs_and_every_parameter_gets_a_gradient(ablation):
    cfg = tiny(ablation)
    torch.manual_seed(0)
    net = JointNet(cfg)
    xyz, f, sx, sf = network_inputs(cfg)
    logits = net(xyz, f, sx, sf)
    assert logits.shape == (2, 512, 20)
    (logits * torch.randn_like(logits)).sum().backward()
    missing = [n for n, p in net.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0]
    assert missing == []
    assert (net.scene_encoder is None) == (not cfg.use_scene)


def test_scene_encoding_shapes_and_broadcast():
    cfg = tiny()
    net = JointNet(cfg).eval()
    xyz, f, sx, sf = network_inputs(cfg)
    enc = net.encode_scene(sx[:1], sf[:1])
    assert [tuple(x.shape) for x, _ in enc.levels] == [(1, 256, 3), (1, 64, 3)]
    assert [tuple(h.shape) for _, h in enc.levels] == [(1, 256, 16), (1, 64, 20)]
    with torch.no_grad():
        batched = net.forward_window(xyz, f, enc)  # one scene encoding for two windows
        single = net.forward_window(xyz[1:], f[1:], enc)
    torch.testing.assert_close(batched[1:], single, rtol=1e-4, atol=1e-5)
    with pytest.raises(ValueError, match="global context"):
        net.forward_window(xyz, f, None)
    with pytest.raises(ValueError, match="scene encoding of batch 2 for 3 windows"):
        net.forward_window(*network_inputs(cfg, batch=3)[:2], net.encode_scene(sx, sf))
    with pytest.raises(ValueError, match="features must be"):
        net.forward_window(xyz, f[..., :2], enc)


def test_folded_network_equals_the_eval_network():
    cfg = tiny()
    torch.manual_seed(0)
    net = JointNet(cfg)
    _randomise_bn(net)
    xyz, f, sx, sf = network_inputs(cfg)
    with pytest.raises(RuntimeError, match="eval mode"):
        net.head.fold_norms()  # a training-mode BN has no statistics to fold
    folded = net.folded()
    assert net.training  # the original is left as it was
    assert not any(isinstance(m, nn.BatchNorm1d) for m in folded.modules())
    assert sum(isinstance(m, nn.BatchNorm1d) for m in net.modules()) > 10
    net.eval()
    with torch.no_grad():
        ref = net.forward_window(xyz, f, net.encode_scene(sx[:1], sf[:1]))
        out = folded.forward_window(xyz, f, folded.encode_scene(sx[:1], sf[:1]))
    torch.testing.assert_close(out, ref, rtol=1e-4, atol=1e-4)
    assert ref.abs().max() > 0.1  # not a degenerate comparison


def test_presets_parameter_counts_and_config_round_trip():
    counts = {
        name: parameter_counts(JointNet(preset(name)))["total"] for name in ("paper", "original", "lite")
    }
    assert abs(counts["original"] - 5.17e6) < 0.01e6  # the authors' code: ≈ 5.17 M
    assert counts["lite"] < counts["paper"] < counts["original"]
    cfg = preset("original", "global")
    assert JointNetConfig.from_dict(cfg.to_dict()) == cfg
    assert cfg.in_channels == 3 and preset("paper").in_channels == 259
    assert preset("paper").local_levels[3].mlp == (512, 512, 726)
    assert preset("original").local_levels[0].mlp == (256, 256)
    assert flop_count(preset("lite")) < flop_count(preset("paper")) < flop_count(preset("original"))
    with pytest.raises(ValueError, match="unknown"):
        JointNetConfig.from_dict({"bogus": 1})


def test_flop_count_by_hand():
    cfg = preset(
        "lite",
        "xyz",
        num_points=100,
        local_levels=(LevelConfig(10, 0.5, 4, (8,)),),
        decoder_mlp=(6,),
        head_channels=5,
        num_classes=3,
    )
    # SA: 10·4 rows × 3 → 8; FP: 10 sources × 8 → 6 (no skip: no input features); head 100 × (6·5 + 5·3)
    assert flop_count(cfg) == 2 * (10 * 4 * 3 * 8 + 10 * 8 * 6 + 100 * (6 * 5 + 5 * 3))


def test_dropout_keeps_a_share_one_minus_p_scaled_and_passes_its_gradient_there():
    from jpseg.points.layers import Dropout

    torch.manual_seed(0)
    x = torch.randn(4, 3000, 16, requires_grad=True)
    layer = Dropout(0.3).train()
    torch.manual_seed(1)
    y = layer(x)
    kept = y != 0
    assert abs(kept.float().mean().item() - 0.7) < 0.005  # 192k draws: ~0.001 standard deviation
    torch.testing.assert_close(y[kept], x[kept] / 0.7)
    y.backward(torch.ones_like(y))
    assert torch.equal(x.grad, kept.float() / 0.7)
    torch.manual_seed(1)
    assert torch.equal(layer(x), y)  # the torch generator's draws: seeds reproduce the mask
    assert layer.eval()(x) is x
