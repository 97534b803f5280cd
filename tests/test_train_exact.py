"""Training stays exact: ``train_points`` (fused layers, the index plan prepared by the data thread,
malloc settings) gives the losses and weights of a plain-autograd reference run, step by step.

The reference is PointNet++ as written: gather, concatenate [offset, feature], one linear map, BN,
ReLU, the MLP, ``amax`` over each group; interpolate each decoder input by gather and weighted
sum, concatenate, one linear map. Its data come from the same sample stream, cut inline.

Both sides compute in float64 and the training comparisons step with plain SGD, so the two agree
to float64 rounding by design: Adam would turn a gradient that is zero up to rounding (a dead
channel's BN shift) into a full step of either sign, and float32 rounding of the ill-conditioned
start would sit close to any useful bound. The bounds below are orders of magnitude above the
rounding and orders below what a wrong kernel, plan or step gives.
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


def collate64(samples: list) -> dict[str, torch.Tensor]:
    """``collate`` with every float tensor in float64."""
    return {k: v.double() if v.is_floating_point() else v for k, v in collate(samples).items()}


def reference_run(cfg: tp.PointsTrainConfig, scenes) -> tuple[list[float], dict[str, torch.Tensor]]:
    """The training loop's recipe in plain autograd and float64, one step after another, no data
    thread, stepped by plain SGD."""
    seed_everything(cfg.seed)
    stream = tp.SampleStream(scenes, cfg, class_weights(label_counts(scenes)))
    model = JointNet(cfg.network).train()
    opt = torch.optim.SGD(model.parameters(), lr=cfg.lr)
    losses = []
    for step in range(cfg.steps):
        for m in model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.momentum = tp.bn_momentum(step)
        batch = collate64(stream.batch(step))
        logits = model(batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"])
        loss = tp.weighted_loss(logits, batch["labels"], batch["weights"])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return losses, model.state_dict()


@pytest.fixture
def float64(monkeypatch):
    """Networks made in float64 and training batches in float64 (the data thread's too)."""
    monkeypatch.setattr(tp, "collate", collate64)
    before = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    yield
    torch.set_default_dtype(before)


@pytest.fixture(scope="module")
def room(tmp_path_factory):
    return scene_from_path(write_room(tmp_path_factory.mktemp("data")))


@pytest.mark.parametrize("ablation", ["global", "normal"])
def test_training_equals_the_plain_autograd_reference(room, tmp_path, monkeypatch, float64, ablation):
    cfg = tp.PointsTrainConfig(
        network=tiny(ablation), batch_size=2, steps=4, seed=3, val_every=100, checkpoint_every=100
    )
    monkeypatch.setattr(torch.optim, "Adam", torch.optim.SGD)  # (train_points steps with Adam)
    fast = tp.train_points(cfg, [room], [], tmp_path / "run")
    trained, _ = load_weights(tmp_path / "run" / "last.safetensors", "points")
    monkeypatch.setattr(SetAbstraction, "forward", reference_sa)
    monkeypatch.setattr(FeaturePropagation, "forward", reference_fp)
    losses, ref = reference_run(cfg, [load_scene(room, cfg.network)])
    assert fast["losses_this_session"] == pytest.approx(losses, rel=1e-9)
    torch.manual_seed(cfg.seed)
    start = JointNet(cfg.network)
    params = dict(start.named_parameters())
    assert set(trained) == set(ref) and all(trained[k].dtype == torch.float64 for k in params)
    # parameters on the scale of the largest update, buffers (BN statistics) on their own
    steps = {k: ref[k] - p.detach() for k, p in params.items()}
    scale = max(float(d.abs().max()) for d in steps.values())
    for k, v in ref.items():
        bound = 1e-6 * scale if k in params else 1e-8 * max(1.0, float(v.abs().max()))
        assert float((trained[k] - v).abs().max()) <= bound, k
    # the updates are no rounding: the reference moved off the network it started from
    assert scale > 1e-4 and not torch.allclose(ref["classifier.weight"], params["classifier.weight"])


@pytest.mark.parametrize("ablation", ["global", "xyz"])
def test_gradients_equal_the_reference(room, monkeypatch, float64, ablation):
    cfg = tp.PointsTrainConfig(network=tiny(ablation), batch_size=3, seed=5)
    scene = load_scene(room, cfg.network)
    stream = tp.SampleStream([scene], cfg, class_weights(label_counts([scene])))
    batch = collate64(stream.batch(0))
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
    assert loss == pytest.approx(ref_loss, rel=1e-12)
    scale = max(float(g.abs().max()) for g in ref.values())
    for k, g in ref.items():  # (a linear bias before a BN has a gradient zero up to rounding)
        assert float((fast[k] - g).abs().max()) <= 1e-6 * scale, k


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
    """The two memory layouts give the same gradients: to float64 rounding in float64, and in
    float32 (what training runs) within a tenth of the gradient scale of float64's (the small
    network's batch-norm gradients at initialisation are ill-conditioned: float32 rounding reaches
    a few 1e-3 of the scale; a wrong layout or kernel errs by O(1))."""
    from jpseg.image import network
    from jpseg.train.image import segmentation_loss

    torch.manual_seed(0)
    net = network.build_network({"encoder": "small", "dropout": 0.0}).train()
    colors = torch.randint(0, 256, (3, 3, 64, 96), dtype=torch.uint8)
    labels = torch.randint(0, 20, (3, 64, 96))

    def grads(fmt, dtype):
        monkeypatch.setattr(
            network.DeepLab, "normalise_input", staticmethod(lambda im: im.to(dtype) * (2 / 255) - 1)
        )
        model = copy.deepcopy(net).to(dtype=dtype, memory_format=fmt)
        loss = segmentation_loss(model(colors.contiguous(memory_format=fmt))[1], labels, None)
        loss.backward()
        return float(loss.detach()), {k: p.grad.double() for k, p in model.named_parameters()}

    ref_loss, ref = grads(torch.contiguous_format, torch.float64)
    scale = max(float(g.abs().max()) for g in ref.values())  # errors on the whole gradient's scale
    loss64, last64 = grads(torch.channels_last, torch.float64)
    loss32, last32 = grads(torch.channels_last, torch.float32)
    assert loss64 == pytest.approx(ref_loss, rel=1e-12) and loss32 == pytest.approx(ref_loss, rel=1e-4)
    for k, g in ref.items():
        assert float((last64[k] - g).abs().max()) <= 1e-9 * scale, k
        assert float((last32[k] - g).abs().max()) <= 0.1 * scale, k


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
