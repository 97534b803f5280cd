"""PointNet++ layers, channels last: set abstraction (sample, group, shared MLP, max-pool) and
feature propagation (interpolate, concatenate, shared MLP).

Both layers fold their first linear map into the cheaper side, which is exact because it is linear
and comes before the normalisation: a set abstraction applies its first layer's feature weights to
the N input points and gathers the result into the M×K groups (instead of transforming M×K
gathered copies), and a feature propagation applies each input's share of its first layer on that
input's own (coarser) points before interpolating. The result equals concatenate-then-MLP, and
the parameters are the original's (one weight matrix and one bias per layer, then BN).
"""

from __future__ import annotations

import torch
from torch import nn

from jpseg.points import ops

#: Batch-norm epsilon of the original (tf.contrib batch_norm, 1e-3).
BN_EPS = 1e-3


def _bn(channels: int) -> nn.BatchNorm1d:
    return nn.BatchNorm1d(channels, eps=BN_EPS, momentum=0.1)


def _normed_relu(bn: nn.BatchNorm1d, h: torch.Tensor) -> torch.Tensor:
    """BatchNorm over all leading dimensions of a channels-last tensor, then ReLU."""
    shape = h.shape
    return torch.relu_(bn(h.reshape(-1, shape[-1]))).view(shape)


class SharedMLP(nn.Module):
    """Per-point Linear → BN → ReLU layers on channels-last input (the first layer is separate)."""

    def __init__(self, in_channels: int, widths: tuple[int, ...]):
        super().__init__()
        self.linears = nn.ModuleList()
        self.norms = nn.ModuleList()
        for w in widths:
            self.linears.append(nn.Linear(in_channels, w))
            self.norms.append(_bn(w))
            in_channels = w

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        for linear, norm in zip(self.linears, self.norms, strict=True):
            h = _normed_relu(norm, linear(h))
        return h


class SetAbstraction(nn.Module):
    """FPS to ``npoint`` centres, ball query (``radius``, ``nsample``), relative xyz concatenated
    to the neighbours' features, shared MLP ``mlp``, max over each group.

    ``forward(xyz (B, N, 3), feats (B, N, C) | None)`` → ``(centres (B, npoint, 3),
    features (B, npoint, mlp[-1]))``. Coordinates are used as given (metres; no centring or
    scaling); only offsets to the group centre enter the MLP, so the layer is translation-invariant.
    """

    def __init__(self, npoint: int, radius: float, nsample: int, in_channels: int, mlp: tuple[int, ...]):
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.in_channels = in_channels
        self.first_xyz = nn.Linear(3, mlp[0])
        self.first_feat = nn.Linear(in_channels, mlp[0], bias=False) if in_channels else None
        self.first_norm = _bn(mlp[0])
        self.mlp = SharedMLP(mlp[0], mlp[1:])
        self.out_channels = mlp[-1]

    def forward(self, xyz: torch.Tensor, feats: torch.Tensor | None) -> tuple[torch.Tensor, torch.Tensor]:
        centre_idx = ops.farthest_point_sample(xyz, self.npoint)
        centres = ops.gather(xyz, centre_idx)
        group = ops.ball_query(xyz, centres, self.radius, self.nsample)
        offsets = ops.gather(xyz, group) - centres.unsqueeze(2)
        h = self.first_xyz(offsets)
        if self.first_feat is not None:
            if feats is None or feats.shape[-1] != self.in_channels:
                raise ValueError(f"set abstraction expects {self.in_channels} input feature channels")
            h = h + ops.gather(self.first_feat(feats), group)
        h = self.mlp(_normed_relu(self.first_norm, h))
        return centres, h.amax(dim=2)


class FeaturePropagation(nn.Module):
    """One decoder level: several inputs, each either already on the target points or interpolated
    onto them by 3-NN inverse-distance weights, concatenated, then a shared MLP.

    ``forward([(features (B, Ns_i, C_i), weights | None), ...])`` where ``weights`` is the
    ``(idx, w)`` pair of :func:`ops.three_nn_weights` (None: the input is on the target points).
    """

    def __init__(self, in_channels: tuple[int, ...], mlp: tuple[int, ...]):
        super().__init__()
        self.in_channels = tuple(in_channels)
        self.first = nn.ModuleList(nn.Linear(c, mlp[0], bias=i == 0) for i, c in enumerate(self.in_channels))
        self.first_norm = _bn(mlp[0])
        self.mlp = SharedMLP(mlp[0], mlp[1:])
        self.out_channels = mlp[-1]

    def forward(
        self, inputs: list[tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor] | None]]
    ) -> torch.Tensor:
        if len(inputs) != len(self.first):
            raise ValueError(f"feature propagation expects {len(self.first)} inputs, got {len(inputs)}")
        h = None
        for (feats, weights), linear in zip(inputs, self.first, strict=True):
            part = linear(feats)
            if weights is not None:
                part = ops.interpolate(part, *weights)
            h = part if h is None else h + part
        return self.mlp(_normed_relu(self.first_norm, h))
