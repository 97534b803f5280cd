"""Training stays exact: ``train_points`` (fused layers, the index plan prepared by the data thread,
malloc settings) gives the losses and weights of a plain-autograd reference run, step by step.

The reference is PointNet++ as written: gather, concatenate [offset, feature], one linear map, BN,
ReLU, the MLP, ``amax`` over each group; interpolate each decoder input by gather and weighted
sum, concatenate, one linear map. Its data come from the same sample stream, cut inline.
"""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from helpers import tiny, write_room

from jpseg.io.scannet import scene_from_path
from jpseg.points import ops
from jpseg.points.data import class_weights, collate, label_counts, load_scene
from jpseg.points.layers import FeaturePropagation, SetAbstraction
from jpseg.points.network import JointNet
from jpseg.train import points as tp
from jpseg.train.common import seed_everything
from jpseg.weights import load_weights


def _mlp(h: torch.Tensor, norm, mlp) -> torch.Tensor:
    shape = h.shape[:-1]
    h = torch.relu(norm(h.reshape(-1, h.shape[-1]))).view(*shape, -1)
    for linear, bn in zip(mlp.linears, mlp.norms, strict=True):
        h = torch.relu(bn(linear(h).reshape(-1, linear.out_features))).view(*shape, -1)
    return h


def reference_sa(self: SetAbstraction, xyz, feats, index=None):
    centres = ops.gather(xyz, ops.farthest_point_sample(xyz, self.npoint))
    group = ops.ball_query(xyz, centres, self.radius, self.nsample)
    x, w = ops.gather(xyz, group) - centres.unsqueeze(2), self.first_xyz.weight
    if self.first_feat is not None:
        x = torch.cat([x, ops.gather(feats, group)], dim=-1)
        w = torch.cat([w, self.first_feat.weight], dim=1)
    return centres, _mlp(F.linear(x, w, self.first_xyz.bias), self.first_norm, self.mlp).amax(dim=2)


def reference_fp(self: FeaturePropagation, inputs):
    b = inputs[0][0].shape[0]
    parts = []
    for feats, weights in inputs:
        if weights is not None:
            idx, w = weights
            feats = (ops.gather(feats, idx) * w.unsqueeze(-1)).sum(dim=-2)
        parts.append(feats.expand(b, *feats.shape[1:]))
    w = torch.cat([linear.weight for linear in self.first], dim=1)
    return _mlp(F.linear(torch.cat(parts, dim=-1), w, self.first[0].bias), self.first_norm, self.mlp)


def reference_run(cfg: tp.PointsTrainConfig, scenes) -> tuple[list[float], dict[str, torch.Tensor]]:
    """The training loop's recipe in plain autograd, one step after another, no data thread."""
    seed_everything(cfg.seed)
    stream = tp.SampleStream(scenes, cfg, class_weights(label_counts(scenes)))
    model = JointNet(cfg.network).train()
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    losses = []
    for step in range(cfg.steps):
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.momentum = tp.bn_momentum(step)
        batch = collate(stream.batch(step))
        logits = model(batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"])
        loss = tp.weighted_loss(logits, batch["labels"], batch["weights"])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses, model.state_dict()


def _before_batch_norm(name: str) -> bool:
    """A linear layer's bias that a training-mode BN subtracts again (and the running mean that
    records it): its gradient is zero up to rounding, which Adam scales up to full steps, so it is
    noise in both runs; in training it has no effect on the outputs."""
    linear_bias = name.endswith(("first_xyz.bias", "first.0.bias")) or (
        ".linears." in name and name.endswith(".bias")
    )
    return linear_bias or name.endswith("running_mean")


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return scene_from_path(write_room(tmp_path_factory.mktemp("data")))


@pytest.mark.parametrize("ablation", ["global", "normal"])
def test_training_equals_the_plain_autograd_reference(room, tmp_path, monkeypatch, ablation):
    cfg = tp.PointsTrainConfig(
        network=tiny(ablation), batch_size=2, steps=4, seed=3, val_every=100, checkpoint_every=100
    )
    fast = tp.train_points(cfg, [room], [], tmp_path / "run")
    trained, _ = load_weights(tmp_path / "run" / "last.safetensors", "points")
    monkeypatch.setattr(SetAbstraction, "forward", reference_sa)
    monkeypatch.setattr(FeaturePropagation, "forward", reference_fp)
    losses, ref = reference_run(cfg, [load_scene(room, cfg.network)])
    assert fast["losses_this_session"] == pytest.approx(losses, rel=1e-5)
    assert set(trained) == set(ref)
    for k, v in ref.items():
        if _before_batch_norm(k):
            continue
        # Adam turns a gradient that is zero up to rounding (a dead channel's BN shift: ~1e-8 with
        # either sign, in both runs) into a full step of ±lr, so allow a few elements apart by up to
        # one step per step; everything else agrees to float rounding
        close = torch.isclose(trained[k], v, rtol=1e-4, atol=1e-5)
        assert close.float().mean() >= 0.8, k
        assert (trained[k] - v).abs().max() <= cfg.steps * cfg.lr, k
    # the reference differs from an untrained network (the comparison has something to compare)
    assert not torch.allclose(
        ref["classifier.weight"], JointNet(cfg.network).state_dict()["classifier.weight"]
    )


@pytest.mark.parametrize("ablation", ["global", "xyz"])
def test_gradients_equal_the_reference(room, monkeypatch, ablation):
    cfg = tp.PointsTrainConfig(network=tiny(ablation), batch_size=3, seed=5)
    scene = load_scene(room, cfg.network)
    stream = tp.SampleStream([scene], cfg, class_weights(label_counts([scene])))
    batch = collate(stream.batch(0))
    torch.manual_seed(0)
    net = JointNet(cfg.network).train()

    def grads(plan):
        torch.manual_seed(1)  # the same dropout mask
        model = copy.deepcopy(net)
        args = (batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"])
        loss = tp.weighted_loss(model(*args, *plan), batch["labels"], batch["weights"])
        loss.backward()
        return float(loss.detach()), {k: p.grad for k, p in model.named_parameters()}

    loss, fast = grads([net.plan(batch["xyz"], batch["scene_xyz"] if cfg.network.use_scene else None)])
    monkeypatch.setattr(SetAbstraction, "forward", reference_sa)
    monkeypatch.setattr(FeaturePropagation, "forward", reference_fp)
    ref_loss, ref = grads([])
    assert loss == pytest.approx(ref_loss, rel=1e-6)
    for k, g in ref.items():
        if not _before_batch_norm(k):  # (those are zero up to rounding)
            # float32 sums over thousands of rows in another order: ~1e-5 of the gradient's scale
            torch.testing.assert_close(
                fast[k], g, rtol=1e-4, atol=1e-4 * float(g.abs().max()), msg=lambda m, k=k: f"{k}: {m}"
            )


def test_plan_gives_the_logits_of_inline_index_work():
    cfg = replace(tiny("global"), dropout=0.0)
    torch.manual_seed(0)
    net = JointNet(cfg).train()
    from helpers import network_inputs

    xyz, feats, sxyz, sfeats = network_inputs(cfg)
    inline = net(xyz, feats, sxyz, sfeats)
    planned = net(xyz, feats, sxyz, sfeats, net.plan(xyz, sxyz))
    assert torch.equal(inline, planned)


def test_prefetcher_returns_each_index_once_in_order_and_recovers_from_skips():
    from jpseg.train.prefetch import Prefetcher

    calls = []

    def fn(i):
        calls.append(i)
        return i * i

    with Prefetcher(fn, stop=6) as p:
        assert [p.get(i) for i in (0, 1, 2)] == [0, 1, 4]
        assert p.get(4) == 16  # not the prepared index (3): computed in place
        assert p.get(5) == 25
    assert calls == [0, 1, 2, 3, 4, 5]  # index 3 was prepared, then dropped; nothing past stop


def test_samples_turn_the_scene_as_rotate_z(room):
    from jpseg.points.data import rotate_z, z_rotation

    net = tiny("global")
    scene = load_scene(room, net)
    idx = np.arange(0, len(scene.xyz), 7)
    for angle in (0.3, 2.0, 5.5):
        xyz, normals = rotate_z(scene.xyz, angle, scene.normals)
        rot = z_rotation(angle)
        assert np.array_equal(scene.centred() @ np.ascontiguousarray(rot.T), xyz)
        np.testing.assert_allclose(scene.point_features(idx, net, rot), normals[idx], rtol=0, atol=1e-6)


def test_image_training_step_in_channels_last_is_as_exact_as_the_contiguous_one(monkeypatch):
    """Both float32 layouts against a float64 run: channels last errs about as little as the
    contiguous layout does (the small network's batch-norm gradients at initialisation are
    ill-conditioned: float32 rounding reaches ~1e-3 of the gradient scale, more or less with the
    thread count and kernel)."""
    from jpseg.image import network
    from jpseg.train.image import segmentation_loss

    torch.manual_seed(0)
    net = network.build_network({"encoder": "small", "dropout": 0.0}).train()
    colors = torch.randint(0, 256, (3, 3, 64, 96), dtype=torch.uint8)
    labels = torch.randint(0, 20, (3, 64, 96))

    def grads(fmt, dtype=torch.float32):
        monkeypatch.setattr(
            network.DeepLab, "normalise_input", staticmethod(lambda im: im.to(dtype) * (2 / 255) - 1)
        )
        model = copy.deepcopy(net).to(dtype=dtype, memory_format=fmt)
        loss = segmentation_loss(model(colors.contiguous(memory_format=fmt))[1], labels, None)
        loss.backward()
        return float(loss.detach()), {k: p.grad.double() for k, p in model.named_parameters()}

    loss, fast = grads(torch.channels_last)
    plain_loss, plain = grads(torch.contiguous_format)
    ref_loss, ref = grads(torch.contiguous_format, torch.float64)
    assert loss == pytest.approx(ref_loss, rel=1e-5) and plain_loss == pytest.approx(ref_loss, rel=1e-5)
    scale = max(float(g.abs().max()) for g in ref.values())  # errors on the whole gradient's scale
    for k, g in ref.items():
        err, plain_err = float((fast[k] - g).abs().max()) / scale, float((plain[k] - g).abs().max()) / scale
        # (a wrong layout or kernel errs by O(1); float32 at this ill-conditioned start by up to ~1e-3)
        assert err <= 3 * plain_err + 2e-3, (k, err, plain_err)


def _reference_sample(scene, net, cfg, weights, rng):
    """make_sample as first written: the whole scene turned by rotate_z, columns by box_points."""
    from jpseg.classes import IGNORE_INDEX, NUM_CLASSES
    from jpseg.points.data import choose_subvolume, rotate_z

    xyz, normals = rotate_z(scene.xyz, rng.uniform(0, 2 * np.pi), scene.normals)
    sub = choose_subvolume(xyz, scene.labels, rng, cfg)
    pick = rng.integers(len(sub.points), size=net.num_points)
    pts, core = sub.points[pick], sub.core[pick]
    ratio = rng.uniform(0, cfg.max_dropout)
    dropped = rng.random(net.num_points) <= ratio
    pts, core = np.where(dropped, pts[0], pts), np.where(dropped, core[0], core)
    labels = scene.labels[pts].astype(np.int64)
    w = np.where(labels != IGNORE_INDEX, weights[np.minimum(labels, NUM_CLASSES - 1)], 0.0) * core * ~dropped
    spts = rng.integers(len(xyz), size=net.scene_points)
    feats = lambda idx: np.concatenate([normals[idx]], axis=1)  # noqa: E731 (normals only: "global")
    return xyz[pts], feats(pts), labels, w.astype(np.float32), xyz[spts], feats(spts)


def test_samples_equal_those_of_the_whole_turned_scene(room):
    from jpseg.points.data import SampleConfig, make_sample

    net, cfg = tiny("global"), SampleConfig()
    scene = load_scene(room, net)
    weights = class_weights(label_counts([scene]))
    for seed in range(4):
        got = make_sample(scene, net, cfg, weights, np.random.default_rng(seed))
        ref = _reference_sample(scene, net, cfg, weights, np.random.default_rng(seed))
        for name, value in zip(
            ("xyz", "feats", "labels", "weights", "scene_xyz", "scene_feats"), ref, strict=True
        ):
            np.testing.assert_allclose(
                getattr(got, name), value, rtol=0, atol=1e-6 if "feats" in name else 0, err_msg=name
            )
