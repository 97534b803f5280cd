"""The joint point network (paper section 3.2): a sub-volume encoder, a scene encoder and a decoder
that joins them, with named presets and the feature switches of the paper's Table 3.

Coordinates: both parts take raw xyz in metres, z up, in **one shared frame** (any frame: only
offsets between points enter the network, so it is translation-invariant; no centring or
scaling is applied). The scene encoding must be computed in the same frame as the windows, since
the decoder interpolates scene features onto window points by 3-NN in that frame.

Per-point input features, in this order: unit normals (3, if ``use_normals``) then image
features (``image_feature_dim``, if ``use_image_features``); with neither, the network sees xyz
offsets only (= PointNet++). Absolute xyz is never a feature, as in the original.

Typical use (the sliding-window predictor computes the scene encoding once per scene)::

    net = JointNet(preset("paper"))
    scene = net.encode_scene(scene_xyz, scene_feats)        # (1, S, 3), (1, S, C)
    logits = net.forward_window(xyz, feats, scene)           # (B, N, 3), (B, N, C) → (B, N, 20)

Training computes the index work of a batch ahead, in its data worker (:meth:`JointNet.plan`: FPS,
ball queries and 3-NN weights depend on coordinates only) and passes it in; the logits are the
same as without a plan.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from torch import nn

from jpseg.errors import InputError
from jpseg.points import ops
from jpseg.points.config import (  # noqa: F401 (re-exported)
    ABLATIONS,
    PRESETS,
    JointNetConfig,
    LevelConfig,
    preset,
)
from jpseg.points.layers import Dropout, FeaturePropagation, SetAbstraction, SharedMLP
from jpseg.weights import load_weights


@dataclass
class SceneEncoding:
    """The scene encoder's outputs: per level ``(xyz (B, M_l, 3), features (B, M_l, C_l))``."""

    levels: list[tuple[torch.Tensor, torch.Tensor]]

    def check_batch(self, batch: int) -> None:
        """An encoding serves ``batch`` windows when it has one scene per window or one for all
        (batch 1: the decoder's 3-NN search and interpolation share it, with no copies)."""
        b = self.levels[0][0].shape[0]
        if b not in (1, batch):
            raise ValueError(f"scene encoding of batch {b} for {batch} windows")

    def take(self, index: torch.Tensor) -> SceneEncoding:
        """The encodings of scene samples ``index`` (one per window of a batch)."""
        return SceneEncoding([(xyz[index], feats[index]) for xyz, feats in self.levels])

    @staticmethod
    def cat(parts: list[SceneEncoding]) -> SceneEncoding:
        """Encodings of several batches of scene samples as one."""
        return SceneEncoding(
            [
                (torch.cat([p.levels[i][0] for p in parts]), torch.cat([p.levels[i][1] for p in parts]))
                for i in range(len(parts[0].levels))
            ]
        )


Index = tuple[torch.Tensor, torch.Tensor]


@dataclass
class Plan:
    """The coordinates-only work of one forward pass (:meth:`JointNet.plan`): per encoder level its
    :meth:`SetAbstraction.index` (window and scene), and per decoder level (in decoder order) the
    3-NN weights of the target points from the coarser window level and from the scene level."""

    local: list[Index]
    scene: list[Index] | None
    window_nn: list[Index]
    scene_nn: list[Index] | None

    def to(self, device: torch.device | str) -> Plan:
        def move(items: list[Index] | None) -> list[Index] | None:
            return None if items is None else [(a.to(device), b.to(device)) for a, b in items]

        return Plan(move(self.local), move(self.scene), move(self.window_nn), move(self.scene_nn))


class Encoder(nn.Module):
    """A stack of set-abstraction levels; returns every level's (xyz, features)."""

    def __init__(self, levels: tuple[LevelConfig, ...], in_channels: int):
        super().__init__()
        self.layers = nn.ModuleList()
        for lv in levels:
            self.layers.append(SetAbstraction(lv.npoint, lv.radius, lv.nsample, in_channels, lv.mlp))
            in_channels = lv.mlp[-1]

    def index(self, xyz: torch.Tensor) -> list[Index]:
        """Every level's :meth:`SetAbstraction.index`, each on the previous level's centres."""
        out = []
        for layer in self.layers:
            out.append(layer.index(xyz))
            xyz = out[-1][0]
        return out

    def forward(
        self, xyz: torch.Tensor, feats: torch.Tensor | None, index: list[Index] | None = None
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        out = []
        for i, layer in enumerate(self.layers):
            xyz, feats = layer(xyz, feats, None if index is None else index[i])
            out.append((xyz, feats))
        return out


class JointNet(nn.Module):
    """Sub-volume encoder + scene encoder + joint decoder + per-point classifier (see module doc)."""

    def __init__(self, config: JointNetConfig):
        super().__init__()
        if config.use_scene and len(config.scene_levels) != len(config.local_levels):
            raise ValueError("the scene encoder needs as many levels as the sub-volume encoder")
        self.config = config
        c0 = config.in_channels
        self.local_encoder = Encoder(config.local_levels, c0)
        self.scene_encoder = Encoder(config.scene_levels, c0) if config.use_scene else None
        local_out = [c0] + [lv.mlp[-1] for lv in config.local_levels]
        scene_out = [lv.mlp[-1] for lv in config.scene_levels]
        self.decoder = nn.ModuleList()
        prev = local_out[-1]
        n = len(config.local_levels)
        for i in range(n):
            target = n - 1 - i  # decoder level i writes onto local level `target` (0 = input points)
            parts = [prev]
            if config.use_scene:
                parts.append(scene_out[target])  # scene level target+1, i.e. index `target`
            if local_out[target]:
                parts.append(local_out[target])
            self.decoder.append(FeaturePropagation(tuple(parts), config.decoder_mlp))
            prev = config.decoder_mlp[-1]
        self.head = SharedMLP(prev, (config.head_channels,))
        self.dropout = Dropout(config.dropout)
        self.classifier = nn.Linear(config.head_channels, config.num_classes)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Xavier-uniform weights, zero biases, BN at identity (the original's initialisation)."""
        for m in self.modules():
            if isinstance(m, nn.Linear):
                nn.init.xavier_uniform_(m.weight)
                if m.bias is not None:
                    nn.init.zeros_(m.bias)
            elif isinstance(m, nn.BatchNorm1d):
                m.reset_parameters()

    def folded(self) -> JointNet:
        """An inference copy in eval mode with every BatchNorm folded into the linear layer before
        it (the same outputs up to float rounding, one pass less per layer; not for training)."""
        net = copy.deepcopy(self).eval().requires_grad_(False)
        for m in net.modules():
            if isinstance(m, SharedMLP | SetAbstraction | FeaturePropagation):
                m.fold_norms()
        return net

    def _check(self, xyz: torch.Tensor, feats: torch.Tensor | None, what: str) -> None:
        if xyz.dim() != 3 or xyz.shape[-1] != 3:
            raise ValueError(f"{what} xyz must be (B, N, 3), got {tuple(xyz.shape)}")
        c = self.config.in_channels
        if c and (feats is None or feats.shape[:2] != xyz.shape[:2] or feats.shape[-1] != c):
            got = None if feats is None else tuple(feats.shape)
            raise ValueError(f"{what} features must be (B, N, {c}), got {got}")

    @torch.no_grad()
    def plan(self, xyz: torch.Tensor, scene_xyz: torch.Tensor | None = None) -> Plan:
        """The index work of ``forward(xyz, ..., scene_xyz, ...)``, from coordinates alone (it reads
        no parameters, so a data thread may run it while the network trains)."""
        local = self.local_encoder.index(xyz)
        scene = None
        if self.scene_encoder is not None:
            if scene_xyz is None:
                raise ValueError("this network uses global context: plan it with the scene sample")
            scene = self.scene_encoder.index(scene_xyz)
        level_xyz = [xyz] + [c for c, _ in local]
        targets = range(len(local) - 1, -1, -1)
        window_nn = [ops.three_nn_weights(level_xyz[t], level_xyz[t + 1]) for t in targets]
        scene_nn = (
            None if scene is None else [ops.three_nn_weights(level_xyz[t], scene[t][0]) for t in targets]
        )
        return Plan(local, scene, window_nn, scene_nn)

    def encode_scene(
        self, scene_xyz: torch.Tensor, scene_feats: torch.Tensor | None, plan: Plan | None = None
    ) -> SceneEncoding | None:
        """Run the scene encoder once on a scene sample ((B, S, 3), (B, S, C)); None without one."""
        if self.scene_encoder is None:
            return None
        self._check(scene_xyz, scene_feats, "scene")
        feats = scene_feats if self.config.in_channels else None
        return SceneEncoding(self.scene_encoder(scene_xyz, feats, None if plan is None else plan.scene))

    def forward_window(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor | None,
        scene: SceneEncoding | None,
        plan: Plan | None = None,
    ) -> torch.Tensor:
        """Per-point class logits (B, N, num_classes) of windows (B, N, 3) with features (B, N, C)."""
        self._check(xyz, feats, "window")
        if self.config.in_channels == 0:
            feats = None
        if self.config.use_scene:
            if scene is None:
                raise ValueError("this network uses global context: pass encode_scene(...)'s result")
            scene.check_batch(xyz.shape[0])
        levels = [(xyz, feats), *self.local_encoder(xyz, feats, None if plan is None else plan.local)]
        h = levels[-1][1]
        n = len(levels) - 1
        for i, fp in enumerate(self.decoder):
            target = n - 1 - i
            t_xyz, t_feats = levels[target]
            nn_w = ops.three_nn_weights(t_xyz, levels[target + 1][0]) if plan is None else plan.window_nn[i]
            parts = [(h, nn_w)]
            if scene is not None:
                s_xyz, s_feats = scene.levels[target]
                nn_w = ops.three_nn_weights(t_xyz, s_xyz) if plan is None else plan.scene_nn[i]
                parts.append((s_feats, nn_w))
            if t_feats is not None:
                parts.append((t_feats, None))
            h = fp(parts)
        return self.classifier(self.dropout(self.head(h)))

    def forward(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor | None,
        scene_xyz: torch.Tensor | None = None,
        scene_feats: torch.Tensor | None = None,
        plan: Plan | None = None,
    ) -> torch.Tensor:
        """Training form: encode the scene samples and label the windows in one call (``plan``:
        :meth:`plan` of the same coordinates, computed ahead)."""
        scene = self.encode_scene(scene_xyz, scene_feats, plan) if self.config.use_scene else None
        return self.forward_window(xyz, feats, scene, plan)


def parameter_counts(net: JointNet) -> dict[str, int]:
    """Trainable parameters per part and in total."""

    def count(m: nn.Module | None) -> int:
        return sum(p.numel() for p in m.parameters() if p.requires_grad) if m is not None else 0

    parts = {
        "local_encoder": count(net.local_encoder),
        "scene_encoder": count(net.scene_encoder),
        "decoder": count(net.decoder),
        "head": count(net.head) + count(net.classifier),
    }
    parts["total"] = sum(parts.values())
    return parts


def flop_count(config: JointNetConfig) -> int:
    """Multiply-add FLOPs (2 per MAC) of the linear layers in one forward pass of one window plus
    its scene sample, as this implementation computes them (first layers folded, see layers.py)."""
    total = 0

    def encoder(levels: tuple[LevelConfig, ...], n_in: int, c_in: int) -> list[int]:
        nonlocal total
        widths = []
        for lv in levels:
            total += 2 * n_in * c_in * lv.mlp[0]  # feature part of the first layer, on the input points
            rows = lv.npoint * lv.nsample
            total += 2 * rows * 3 * lv.mlp[0]
            for a, b in zip(lv.mlp[:-1], lv.mlp[1:], strict=True):
                total += 2 * rows * a * b
            n_in, c_in = lv.npoint, lv.mlp[-1]
            widths.append(c_in)
        return widths

    c0 = config.in_channels
    local = encoder(config.local_levels, config.num_points, c0)
    scene = encoder(config.scene_levels, config.scene_points, c0) if config.use_scene else []
    npts = [config.num_points] + [lv.npoint for lv in config.local_levels]
    spts = [lv.npoint for lv in config.scene_levels]
    chans = [c0, *local]
    prev_c, prev_n = chans[-1], npts[-1]
    d0 = config.decoder_mlp[0]
    for target in range(len(config.local_levels) - 1, -1, -1):
        total += 2 * prev_n * prev_c * d0
        if config.use_scene:
            total += 2 * spts[target] * scene[target] * d0
        total += 2 * npts[target] * chans[target] * d0
        for a, b in zip(config.decoder_mlp[:-1], config.decoder_mlp[1:], strict=True):
            total += 2 * npts[target] * a * b
        prev_c, prev_n = config.decoder_mlp[-1], npts[target]
    total += (
        2 * config.num_points * (prev_c * config.head_channels + config.head_channels * config.num_classes)
    )
    return total


def load_point_network(
    path: str | Path, device: torch.device | str = "cpu"
) -> tuple[JointNet, dict[str, Any]]:
    """An eval-mode joint network from a jpseg ``points`` weights file, on ``device``, with the file's
    metadata (as :func:`jpseg.image.network.network_from_weights` for the image network)."""
    state, meta = load_weights(path, "points", device)
    config = meta.get("config", {})
    try:
        net = JointNet(JointNetConfig.from_dict(config.get("network", config)))
        net.load_state_dict(state)
    except (TypeError, ValueError, KeyError, RuntimeError) as exc:
        raise InputError(
            f"weights do not fit the point network they describe ({exc})".replace("\n", " "), path
        ) from None
    return net.to(device).eval(), meta
