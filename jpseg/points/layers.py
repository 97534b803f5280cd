"""PointNet++ layers, channels last: set abstraction (sample, group, shared MLP, max-pool) and
feature propagation (interpolate, concatenate, shared MLP).

Both layers fold their first linear map into the cheaper side, which is exact because it is linear
and comes before the normalisation: a set abstraction applies its first layer's feature weights to
the N input points and gathers the result into the M×K groups (instead of transforming M×K
gathered copies), and a feature propagation applies each input's share of its first layer on that
input's own (coarser) points before interpolating. The result equals concatenate-then-MLP, and
the parameters are the original's (one weight matrix and one bias per layer, then BN). The parts
of a first layer are accumulated in place into one buffer (in a set abstraction by a custom
autograd function, so training keeps that one buffer too: no copy of the M×K×C groups for the
in-place step, and a backward pass of one row scatter and one small matmul). The max over each
group takes its gradient through the winners' indices. In training (float32/64 on the CPU), two
steps of a set abstraction run as single functions with BN's gradient in closed form: the first
layer with its BN and ReLU (:class:`_GroupedNormRelu`: the BN input gradient is only ever summed
per table row and against the offsets, in closed form on the small side), and the last BN → ReLU →
max (:class:`_NormReluMax`: the normalised groups are only read for their maxima; the backward is
one affine pass over the groups plus the winners' share, with no ReLU output and no dense max
gradient). For inference, ``fold_norms`` folds each eval-mode BN into the linear layer before it
(``JointNet.folded``).

The index work of a set abstraction (FPS, ball query) depends on coordinates only:
:meth:`SetAbstraction.index` computes it apart, so training can prepare it ahead in a data
worker and pass it in (``forward(..., index=...)``); the result is the same.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from jpseg.compiled import kernel
from jpseg.points import ops

#: Batch-norm epsilon of the original (tf.contrib batch_norm, 1e-3).
BN_EPS = 1e-3


def _bn(channels: int) -> nn.BatchNorm1d:
    return nn.BatchNorm1d(channels, eps=BN_EPS, momentum=0.1)


def _normed_relu(bn: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """BatchNorm (or the Identity that replaces a folded one) over all leading dimensions of a
    channels-last tensor, then ReLU."""
    shape = h.shape
    return torch.relu_(bn(h.reshape(-1, shape[-1]))).view(shape)


@torch.no_grad()
def _fold(norm: nn.Module, linears: list[nn.Linear], biased: nn.Linear) -> nn.Module:
    """Fold an eval-mode BatchNorm that follows the sum of ``linears`` into their weights and into
    ``biased``'s bias; returns the Identity that takes the norm's place (idempotent)."""
    if not isinstance(norm, nn.BatchNorm1d):
        return norm
    if norm.training:
        raise RuntimeError("fold BatchNorm in eval mode only (it uses the running statistics)")
    scale = norm.weight / torch.sqrt(norm.running_var + norm.eps)
    for linear in linears:
        linear.weight.mul_(scale[:, None])
    biased.bias.mul_(scale).add_(norm.bias - norm.running_mean * scale)
    return nn.Identity()


def _grouped(table: torch.Tensor, rows: torch.Tensor, offsets: torch.Tensor, weight_t: torch.Tensor):
    """``table[rows] + offsets @ weight_t`` in one buffer (the offsets' part accumulated in place)."""
    h = nn.functional.embedding(rows, table)
    h.view(-1, h.shape[-1]).addmm_(offsets.reshape(-1, 3), weight_t)
    return h


def _row_sums(grad: torch.Tensor, rows: torch.Tensor, num_rows: int) -> torch.Tensor:
    """The gather's backward: ``grad`` (…, C) summed into the ``num_rows`` table rows it read
    (index_add_ is several times faster than embedding's backward here)."""
    flat = grad.reshape(-1, grad.shape[-1])
    return flat.new_zeros(num_rows, flat.shape[1]).index_add_(0, rows.reshape(-1), flat)


class _GroupedFirstLayer(torch.autograd.Function):
    """:func:`_grouped`: ``table`` (R, C) rows gathered at ``rows`` (B, M, K), plus the (B, M, K, 3)
    offsets' part. The offsets carry no gradient; backward is the gather's row scatter-add and
    ``offsetsᵀ @ grad``."""

    @staticmethod
    def forward(ctx, table: torch.Tensor, rows: torch.Tensor, offsets: torch.Tensor, weight_t: torch.Tensor):
        ctx.save_for_backward(rows, offsets)
        ctx.num_rows = table.shape[0]
        return _grouped(table, rows, offsets, weight_t)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        rows, offsets = ctx.saved_tensors
        grad = grad.contiguous()
        g_table = _row_sums(grad, rows, ctx.num_rows) if ctx.needs_input_grad[0] else None
        g_weight = (
            offsets.reshape(-1, 3).t() @ grad.view(-1, grad.shape[-1]) if ctx.needs_input_grad[3] else None
        )
        return g_table, None, None, g_weight


@kernel()
def _row_moments(rows: np.ndarray, offsets: np.ndarray, count: np.ndarray, row_off: np.ndarray) -> None:
    """How many entries read each table row (``count`` (R, 1)) and the sum of their offsets
    (``row_off`` (R, 3)), for ``rows`` (S,) and ``offsets`` (S, 3); both start at zero."""
    for s in range(len(rows)):
        r = rows[s]
        count[r, 0] += 1
        for a in range(3):
            row_off[r, a] += offsets[s, a]


class _GroupedNormRelu(torch.autograd.Function):
    """``relu(batch_norm(table[rows] + offsets @ weight_t))`` in training mode (the first layer of a
    set abstraction, its BN and ReLU). Forward as the three apart (:func:`_grouped`, native BN,
    ReLU in place), but the first layer's output is not kept. The backward never forms BN's input
    gradient ``scale·g_z + a·(h − μ) + b`` on the (B, M, K, C) groups: the first layer's backward
    only sums it over each table row and against the offsets, and those sums of ``h − μ`` come in
    closed form from the table (centred), each row's count and offset sum, and the offsets' 3×3
    moments. What is left on the groups is ReLU's mask, the row scatter and ``offsetsᵀ @ g_z``."""

    @staticmethod
    def forward(ctx, table, rows, offsets, weight_t, gamma, beta, running_mean, running_var, momentum, eps):
        h = _grouped(table, rows, offsets, weight_t)
        y, mean, invstd = torch.ops.aten.native_batch_norm(
            h.view(-1, h.shape[-1]), gamma, beta, running_mean, running_var, True, momentum, eps
        )  # (updates the running statistics in place, as nn.BatchNorm1d does)
        y = y.view(h.shape).relu_()
        ctx.save_for_backward(table, rows, offsets, weight_t, gamma, mean, invstd, y)
        return y

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        table, rows, offsets, weight_t, gamma, mean, invstd, y = ctx.saved_tensors
        flat_rows, flat_off = rows.reshape(-1), offsets.reshape(-1, 3)
        n = flat_rows.numel()
        g_z = torch.ops.aten.threshold_backward(grad, y, 0).view(n, -1)  # at BN's output
        g_rows = _row_sums(g_z, flat_rows, table.shape[0])
        g_off = flat_off.t() @ g_z  # (3, C)
        centred = table - mean  # h − μ = (table row − μ) + offsets @ weight_t
        g_beta = g_rows.sum(0)
        g_gamma = invstd * ((centred * g_rows).sum(0) + (weight_t * g_off).sum(0))  # Σ g_z·x̂
        scale = gamma * invstd
        a, shift = scale * invstd * g_gamma / -n, scale * g_beta / -n  # BN's input gradient:
        # scale·g_z + a·(h − μ) + shift, summed over each table row and against the offsets
        count, row_off = table.new_zeros(table.shape[0], 1), table.new_zeros(table.shape[0], 3)
        _row_moments(flat_rows.numpy(), flat_off.detach().numpy(), count.numpy(), row_off.numpy())
        g_table = scale * g_rows + a * (count * centred + row_off @ weight_t) + count * shift
        g_weight = (
            scale * g_off
            + a * (row_off.t() @ centred + (flat_off.t() @ flat_off) @ weight_t)
            + flat_off.sum(0)[:, None] * shift
        )
        return g_table, None, None, g_weight, g_gamma, g_beta, None, None, None, None


def _group_max(h: torch.Tensor) -> torch.Tensor:
    """Max over the group dimension (2) of (B, M, K, C). With gradient, ``max`` with indices: its
    backward scatters into the winners (ties, which only identical rows or ReLU zeros produce, go
    to the first; the parameter gradients are the same as ``amax``'s, which splits them)."""
    return h.max(dim=2).values if h.requires_grad else h.amax(dim=2)


@kernel()
def _max_index(z: np.ndarray, val: np.ndarray, idx: np.ndarray) -> None:
    """``val, idx = z.max(axis=1)`` of (G, K, C), the first index among ties (as ``torch.max``)."""
    groups, k_size, channels = z.shape
    for g in range(groups):
        for c in range(channels):
            val[g, c] = z[g, 0, c]
            idx[g, c] = 0
        for k in range(1, k_size):
            for c in range(channels):
                v = z[g, k, c]
                if v > val[g, c]:
                    val[g, c] = v
                    idx[g, c] = k


class _NormReluMax(torch.autograd.Function):
    """``relu(batch_norm(h)).max(dim=2)`` of (B, M, K, C) in training mode, = ``relu`` of the max
    of the normalised groups (ReLU is monotonic; the winners are the same, first among ties). The
    backward's input gradient is BN's, ``γ·σ⁻¹·(g_z − mean(g_z) − x̂·mean(g_z·x̂))``, where ``g_z``
    is zero but at the winners: an affine map of ``h`` plus the winners' term scattered in."""

    @staticmethod
    def forward(ctx, h, weight, bias, running_mean, running_var, momentum: float, eps: float):
        b, m, k, c = h.shape
        z, mean, invstd = torch.ops.aten.native_batch_norm(
            h.reshape(-1, c), weight, bias, running_mean, running_var, True, momentum, eps
        )  # (updates the running statistics in place, as nn.BatchNorm1d does)
        val = z.new_empty(b * m, c)
        idx = torch.empty(b * m, c, dtype=torch.int64)
        _max_index(z.view(b * m, k, c).numpy(), val.numpy(), idx.numpy())
        out = val.view(b, m, c).relu_()
        idx = idx.view(b, m, 1, c)
        ctx.save_for_backward(h, weight, mean, invstd, idx, out)
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        h, weight, mean, invstd, idx, out = ctx.saved_tensors
        n = h.numel() // h.shape[-1]
        g_z = grad * (out > 0)  # BN's output gradient at the winners (zero everywhere else)
        x_hat = (h.gather(2, idx).squeeze(2) - mean) * invstd
        g_bias = g_z.sum((0, 1))
        g_weight = (g_z * x_hat).sum((0, 1))
        scale = weight * invstd
        a = scale * invstd * g_weight / -n
        g_h = torch.addcmul(scale * g_bias / -n - a * mean, h, a)
        g_h.scatter_add_(2, idx, (scale * g_z).unsqueeze(2))
        return g_h, g_weight, g_bias, None, None, None, None


def _fusable(norm: nn.Module, t: torch.Tensor) -> bool:
    """Whether a training step may run ``norm`` inside a fused function: a training-mode BN and a
    float32/64 CPU input with gradient (autocast's bfloat16 takes the plain layers)."""
    return (
        isinstance(norm, nn.BatchNorm1d)
        and norm.training
        and norm.track_running_stats
        and torch.is_grad_enabled()
        and t.requires_grad
        and t.device.type == "cpu"
        and t.dtype in (torch.float32, torch.float64)
        and not torch.is_autocast_enabled("cpu")
    )


def _norm_args(norm: nn.BatchNorm1d) -> tuple:
    """A training batch's BN arguments (weight, bias, running mean and variance, momentum, eps),
    with nn.BatchNorm1d's bookkeeping (the batch counted)."""
    norm.num_batches_tracked.add_(1)
    momentum = 1.0 / float(norm.num_batches_tracked) if norm.momentum is None else norm.momentum
    return norm.weight, norm.bias, norm.running_mean, norm.running_var, momentum, norm.eps


def _norm_relu_max(norm: nn.Module, h: torch.Tensor) -> torch.Tensor:
    """A set abstraction's last step: ``norm`` → ReLU → max over the groups of (B, M, K, C), by
    :class:`_NormReluMax` where it applies (:func:`_fusable`)."""
    if not _fusable(norm, h):
        return _group_max(_normed_relu(norm, h))
    return _NormReluMax.apply(h.contiguous(), *_norm_args(norm))


class Dropout(nn.Dropout):
    """``nn.Dropout`` with the mask drawn as ``uniform >= p`` from the same generator (the same
    distribution; torch's ``bernoulli_`` costs more than ``rand`` on the CPU)."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0:
            return x
        if self.p == 1:
            return x * 0
        mask = (torch.rand_like(x) >= self.p).to(x.dtype).mul_(1 / (1 - self.p))
        return x * mask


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

    def fold_norms(self) -> None:
        """Fold the eval-mode BatchNorms into the linear layers (inference only)."""
        for i, linear in enumerate(self.linears):
            self.norms[i] = _fold(self.norms[i], [linear], linear)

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

    def fold_norms(self) -> None:
        """Fold the eval-mode BatchNorms into the linear layers (inference only)."""
        firsts = [self.first_xyz] + ([self.first_feat] if self.first_feat is not None else [])
        self.first_norm = _fold(self.first_norm, firsts, self.first_xyz)
        self.mlp.fold_norms()

    @torch.no_grad()
    def index(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The coordinates-only part: ``(centres (B, npoint, 3), groups (B, npoint, nsample))``."""
        centres = ops.gather(xyz, ops.farthest_point_sample(xyz, self.npoint))
        return centres, ops.ball_query(xyz, centres, self.radius, self.nsample)

    def forward(
        self,
        xyz: torch.Tensor,
        feats: torch.Tensor | None,
        index: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``index``: this layer's :meth:`index` of ``xyz`` when computed ahead."""
        centres, group = self.index(xyz) if index is None else index
        offsets = ops.gather(xyz, group) - centres.unsqueeze(2)
        if self.first_feat is None:
            table, rows = self.first_xyz.bias[None], torch.zeros_like(group)
        else:
            if feats is None or feats.shape[-1] != self.in_channels:
                raise ValueError(f"set abstraction expects {self.in_channels} input feature channels")
            # the feature part (and the bias) on the N input points, gathered into the groups, then
            # the offsets' part accumulated in place: no second M×K×C temporary (the two Linear
            # modules hold the parameters; their forward is not called)
            table = nn.functional.linear(feats, self.first_feat.weight, self.first_xyz.bias)
            rows = ops.flat_index(table, group)
            table = table.reshape(-1, table.shape[-1])
        # (in place, so autocast does not cast for it: match the table's dtype by hand)
        offsets, weight_t = offsets.to(table.dtype), self.first_xyz.weight.t().to(table.dtype)
        linears, norms = self.mlp.linears, self.mlp.norms
        if linears and _fusable(self.first_norm, table):  # (a first norm that is the last: see below)
            h = _GroupedNormRelu.apply(table, rows, offsets, weight_t, *_norm_args(self.first_norm))
        else:
            h = _GroupedFirstLayer.apply(table, rows, offsets, weight_t)
            if not linears:
                return centres, _norm_relu_max(self.first_norm, h)
            h = _normed_relu(self.first_norm, h)
        for linear, norm in zip(linears[:-1], norms[:-1], strict=True):
            h = _normed_relu(norm, linear(h))
        return centres, _norm_relu_max(norms[-1], linears[-1](h))


class FeaturePropagation(nn.Module):
    """One decoder level: several inputs, each either already on the target points or interpolated
    onto them by 3-NN inverse-distance weights, concatenated, then a shared MLP.

    ``forward([(features (B, Ns_i, C_i), weights | None), ...])`` where ``weights`` is the
    ``(idx, w)`` pair of :func:`ops.three_nn_weights` (None: the input is on the target points).
    The parts are summed in place into the first one, so the first input carries the full batch;
    a later interpolated input may be of batch 1 (shared, as the scene encoding is).
    """

    def __init__(self, in_channels: tuple[int, ...], mlp: tuple[int, ...]):
        super().__init__()
        self.in_channels = tuple(in_channels)
        self.first = nn.ModuleList(nn.Linear(c, mlp[0], bias=i == 0) for i, c in enumerate(self.in_channels))
        self.first_norm = _bn(mlp[0])
        self.mlp = SharedMLP(mlp[0], mlp[1:])
        self.out_channels = mlp[-1]

    def fold_norms(self) -> None:
        """Fold the eval-mode BatchNorms into the linear layers (inference only)."""
        self.first_norm = _fold(self.first_norm, list(self.first), self.first[0])
        self.mlp.fold_norms()

    def forward(
        self, inputs: list[tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor] | None]]
    ) -> torch.Tensor:
        if len(inputs) != len(self.first):
            raise ValueError(f"feature propagation expects {len(self.first)} inputs, got {len(inputs)}")
        h = None
        for (feats, weights), linear in zip(inputs, self.first, strict=True):
            if h is not None and weights is None:  # already on the target points: accumulate in place
                w = linear.weight.t().to(h.dtype)  # (autocast does not cast for in-place ops)
                h.view(-1, h.shape[-1]).addmm_(feats.reshape(-1, feats.shape[-1]).to(h.dtype), w)
                continue
            part = linear(feats)
            if weights is not None:
                part = ops.interpolate(part, *weights)
            h = part if h is None else h.add_(part)
        return self.mlp(_normed_relu(self.first_norm, h))
