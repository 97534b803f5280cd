"""Pixel features → vertex features (paper section 3.1, the "back-projection").

For every view, each hit pixel's 256-d feature, bilinearly upsampled from the network's
1/4-resolution map and L2-normalised per pixel (as the original code), goes to the three vertices of
the triangle its ray hit, weighted by the barycentric weights; sums run over **all** pixels of all
views (the original lost repeated vertices within a batch); each vertex's sum is finally
unit-normalised. Vertices no pixel saw keep zeros, and a view count records how many views saw each
vertex. Softmax class probabilities are accumulated the same way (without the per-pixel
normalisation) and averaged, for the 2D-only "DeepLab" baseline.

Speed: the full-resolution 256-channel map is never built. One compiled pass (numba) walks the
view cell by cell of the bilinear grid (the pixels that read the same four low-resolution
features): a pixel's norm comes from the 10 dot products of its cell's four corners, every pixel's
barycentric × bilinear weights are summed per vertex inside the cell, and each vertex the cell saw
then gets one 4-term combination of the corners added to its row (the two halves of the cell
rows in two threads, each into rows of its own, added to the output in order). A view costs one
read of its hits and of the feature map, and one update of each (vertex, cell) pair.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch

from jpseg.compiled import kernel

#: The per-pixel normalisation divides by ``max(norm, NORM_EPS)`` (torch's ``F.normalize``).
NORM_EPS = 1e-12
#: Bytes of float32 sums one pass over the views keeps (:func:`vertex_passes`): 1 GiB is about
#: 970 k vertices of 256 features and 20 class probabilities; a larger mesh takes several passes.
PASS_BYTES = 1 << 30


@dataclass(frozen=True)
class AxisTaps:
    """Bilinear upsampling along one axis, as ``F.interpolate(mode="bilinear", align_corners=False)``:
    output index ``i`` reads input ``lo[i]`` with weight ``1 - frac[i]`` and ``lo[i] + 1`` with
    ``frac[i]`` (at the last input, ``frac`` is 0)."""

    lo: np.ndarray
    frac: np.ndarray


@lru_cache(maxsize=16)
def axis_taps(out_size: int, in_size: int) -> AxisTaps:
    """The bilinear taps of one axis (torch's source index rule, clamped at the borders)."""
    scale = in_size / out_size
    src = np.maximum((np.arange(out_size, dtype=np.float64) + 0.5) * scale - 0.5, 0.0)
    lo = np.minimum(np.floor(src).astype(np.int64), in_size - 1)
    frac = np.where(lo < in_size - 1, src - lo, 0.0)
    lo.setflags(write=False)
    frac.setflags(write=False)
    return AxisTaps(lo, frac)


def _channels_last(values: torch.Tensor) -> np.ndarray:
    """(C, h, w) → (h, w, C) float32 numpy; no copy when the network ran channels-last."""
    return np.ascontiguousarray(values.detach().permute(1, 2, 0).float().numpy())


@lru_cache(maxsize=16)
def cell_ranges(out_size: int, in_size: int) -> np.ndarray:
    """(in_size + 1,) start of each cell's output indices along one axis (the taps' ``lo`` is
    non-decreasing, so a cell's pixels are one run): cell ``c`` is ``start[c]:start[c + 1]``."""
    starts = np.searchsorted(axis_taps(out_size, in_size).lo, np.arange(in_size + 1)).astype(np.int64)
    starts.setflags(write=False)
    return starts


@kernel(fastmath=True)
def _corner_gram(a, b, d, e):
    """The 10 dot products of a cell's corners 00, 01, 10, 11: the four squared norms, then
    00·01, 10·11, 00·10, 01·11, 00·11, 01·10 (float32 partial sums, reassociated)."""
    g0 = g1 = g2 = g3 = g4 = g5 = g6 = g7 = g8 = g9 = np.float32(0.0)
    for c in range(len(a)):
        g0 += a[c] * a[c]
        g1 += b[c] * b[c]
        g2 += d[c] * d[c]
        g3 += e[c] * e[c]
        g4 += a[c] * b[c]
        g5 += d[c] * e[c]
        g6 += a[c] * d[c]
        g7 += b[c] * e[c]
        g8 += a[c] * e[c]
        g9 += b[c] * d[c]
    return g0, g1, g2, g3, g4, g5, g6, g7, g8, g9


@kernel(fastmath={"contract", "reassoc"}, inline="always")
def _combine(row, a, b, d, e, f00, f01, f10, f11) -> None:
    """``row += a·f00 + b·f01 + d·f10 + e·f11`` (vectorised: the sum may be reassociated)."""
    for c in range(len(row)):
        row[c] += a * f00[c] + b * f01[c] + d * f10[c] + e * f11[c]


@kernel(fastmath={"contract", "reassoc"})
def _add_rows(out, rows, buffer) -> None:
    """``out[rows[s]] += buffer[s]`` for every s (rows unique)."""
    for s in range(len(rows)):
        o, r = out[rows[s]], buffer[s]
        for c in range(len(o)):
            o[c] += r[c]


@kernel()
def _sum_cells(
    triangle,
    bary,
    faces,
    feats,
    probs,
    y_start,
    y_frac,
    x_start,
    x_frac,
    rows_from,
    rows_to,
    lo,
    hi,
    mark,
    slot,
    vertices,
    feat_rows,
    prob_rows,
    cell_of,
    entry,
    counter,
    view,
) -> int:
    """Sum the cells of rows ``rows_from:rows_to`` of one view: weighted features (per-pixel
    normalised) and probabilities (not normalised) into ``feat_rows`` / ``prob_rows``, one row per
    vertex of ``lo:hi`` in the order the cells meet them (so the rows a cell updates sit together;
    other vertices are passed over). For vertex ``v``, local index ``u = v - lo``:
    ``mark[u] == view`` flags it met, ``slot[u]`` is its row, ``vertices`` lists the met ``u``;
    inside a cell, ``cell_of[u]`` holds the stamp of the last cell that met it (``counter`` counts
    cells) and ``entry[u]`` its entry there. Returns the number of vertices met."""
    low_h, low_w = len(y_start) - 1, len(x_start) - 1
    classes = probs.shape[2]
    most = 3 * int(np.max(np.diff(y_start))) * int(np.max(np.diff(x_start)))
    local = np.empty(most, np.int64)  # the cell's vertices' rows
    weights = np.empty(8 * most)  # theirs: 4 corners' feature weights, then 4 probability weights
    offsets = np.empty(3, np.int64)  # the current triangle's vertices' offsets into ``weights``
    seen = 0
    for cy in range(rows_from, rows_to):
        for cx in range(low_w):
            cy1, cx1 = min(cy + 1, low_h - 1), min(cx + 1, low_w - 1)  # (the far corner has weight 0 there)
            f00, f01, f10, f11 = feats[cy, cx], feats[cy, cx1], feats[cy1, cx], feats[cy1, cx1]
            n, last, gram = 0, -1, False
            counter[0] += 1
            stamp = counter[0]  # this cell's, unique over the accumulator's views
            g0 = g1 = g2 = g3 = g4 = g5 = g6 = g7 = g8 = g9 = 0.0
            for i in range(y_start[cy], y_start[cy + 1]):
                ly = y_frac[i]
                for j in range(x_start[cx], x_start[cx + 1]):
                    t = triangle[i, j]
                    if t < 0:
                        continue
                    if not gram:  # the corners' dot products, once per cell that has a hit
                        g0, g1, g2, g3, g4, g5, g6, g7, g8, g9 = _corner_gram(f00, f01, f10, f11)
                        gram = True
                    lx = x_frac[j]
                    w0, w1, w2, w3 = (1 - ly) * (1 - lx), (1 - ly) * lx, ly * (1 - lx), ly * lx
                    sq = (
                        w0 * w0 * g0
                        + w1 * w1 * g1
                        + w2 * w2 * g2
                        + w3 * w3 * g3
                        + 2
                        * (
                            w0 * w1 * g4
                            + w2 * w3 * g5
                            + w0 * w2 * g6
                            + w1 * w3 * g7
                            + w0 * w3 * g8
                            + w1 * w2 * g9
                        )
                    )
                    inv = 1.0 / max(np.sqrt(max(sq, 0.0)), NORM_EPS)
                    if t != last:  # a new triangle in this cell: find (or add) its vertices' entries
                        last = t
                        for k in range(3):
                            v = faces[t, k]
                            if v < lo or v >= hi:  # another pass's vertex
                                offsets[k] = -1
                                continue
                            u = v - lo
                            if mark[u] != view:  # first seen in this view: a zeroed row of its own
                                mark[u], slot[u], vertices[seen] = view, seen, u
                                feat_rows[seen] = 0.0
                                prob_rows[seen] = 0.0
                                seen += 1
                            if cell_of[u] != stamp:  # first met in this cell: an entry of its own
                                cell_of[u], entry[u], local[n] = stamp, n, slot[u]
                                for c in range(8 * n, 8 * n + 8):
                                    weights[c] = 0.0
                                n += 1
                            offsets[k] = 8 * entry[u]
                    for k in range(3):
                        b, q = bary[i, j, k], offsets[k]
                        if q < 0:
                            continue
                        bn = b * inv
                        weights[q] += bn * w0
                        weights[q + 1] += bn * w1
                        weights[q + 2] += bn * w2
                        weights[q + 3] += bn * w3
                        weights[q + 4] += b * w0
                        weights[q + 5] += b * w1
                        weights[q + 6] += b * w2
                        weights[q + 7] += b * w3
            for q in range(n):
                r, o = local[q], 8 * q
                _combine(
                    feat_rows[r],
                    np.float32(weights[o]),
                    np.float32(weights[o + 1]),
                    np.float32(weights[o + 2]),
                    np.float32(weights[o + 3]),
                    f00,
                    f01,
                    f10,
                    f11,
                )
                if classes:
                    _combine(
                        prob_rows[r],
                        np.float32(weights[o + 4]),
                        np.float32(weights[o + 5]),
                        np.float32(weights[o + 6]),
                        np.float32(weights[o + 7]),
                        probs[cy, cx],
                        probs[cy, cx1],
                        probs[cy1, cx],
                        probs[cy1, cx1],
                    )
    return seen


@kernel()
def _merge(out_feats, out_probs, counts, halves, seen, view) -> int:
    """Add both halves' rows to the output (``halves``: each half's mark, slot, vertices, feature
    and probability rows as :func:`_sum_cells` fills them; ``seen``: how many each met) and count
    each vertex once; returns the number the view saw."""
    total = 0
    for h in range(2):
        vertices = halves[h][2][: seen[h]]
        _add_rows(out_feats, vertices, halves[h][3])
        _add_rows(out_probs, vertices, halves[h][4])
        for v in vertices:
            if h == 0 or halves[0][0][v] != view:  # the second half: not met by the first
                counts[v] += 1
                total += 1
    return total


@lru_cache(maxsize=1)
def _pool() -> ThreadPoolExecutor:
    """The thread that sums the second half of a view's cells (one per process)."""
    return ThreadPoolExecutor(1, thread_name_prefix="jpseg-accumulate")


class VertexAccumulator:
    """Sums view after view into per-vertex features, class probabilities and view counts, for
    the vertices ``lo:hi`` of the mesh (all by default: a pass of :func:`vertex_passes`)."""

    def __init__(
        self,
        num_vertices: int,
        faces: np.ndarray,
        feature_channels: int,
        num_classes: int,
        lo: int = 0,
        hi: int | None = None,
    ):
        self.lo, self.hi = int(lo), int(num_vertices if hi is None else hi)
        if not 0 <= self.lo <= self.hi <= num_vertices:
            raise ValueError(f"vertex range {lo}:{hi} is not within the mesh's {num_vertices}")
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)  # (no copy when int64 already)
        n = self.num_vertices = self.hi - self.lo
        self.features = np.zeros((n, feature_channels), dtype=np.float32)
        self.probs = np.zeros((n, num_classes), dtype=np.float32)
        self.counts = np.zeros(n, dtype=np.int32)
        # the scratch of each half of a view's cells (:func:`_sum_cells`; np.empty: only the rows a
        # view uses are ever touched)
        self._halves = tuple(
            (
                np.full(n, -1, np.int64),
                np.empty(n, np.int64),
                np.empty(n, np.int64),
                np.empty((n, feature_channels), np.float32),
                np.empty((n, num_classes), np.float32),
                np.full(n, -1, np.int64),
                np.empty(n, np.int64),
                np.zeros(1, np.int64),
            )
            for _ in range(2)
        )
        self.views = 0

    def add(
        self,
        triangle: np.ndarray,
        bary: np.ndarray,
        features: torch.Tensor,
        probs: torch.Tensor | None = None,
    ) -> int:
        """Add one view: hits (H, W) and (H, W, 3), features (C, h, w), probabilities (K, h, w).
        Returns the number of the accumulator's vertices the view saw."""
        height, width = triangle.shape
        low_h, low_w = features.shape[1:]
        feats = _channels_last(features)
        prob = _channels_last(probs) if probs is not None else np.zeros((low_h, low_w, 0), np.float32)
        args = (
            triangle,
            np.ascontiguousarray(bary, dtype=np.float32),
            self.faces,
            feats,
            prob,
            cell_ranges(height, low_h),
            axis_taps(height, low_h).frac,
            cell_ranges(width, low_w),
            axis_taps(width, low_w).frac,
        )
        # the two halves of the cell rows in two threads (always two halves: the same sums on
        # any machine), then merged in order
        mid = low_h // 2
        span = (self.lo, self.hi)
        second = _pool().submit(_sum_cells, *args, mid, low_h, *span, *self._halves[1], self.views)
        first_seen = _sum_cells(*args, 0, mid, *span, *self._halves[0], self.views)
        seen = _merge(
            self.features,
            self.probs,
            self.counts,
            tuple(h[:5] for h in self._halves),
            np.array([first_seen, second.result()]),
            self.views,
        )
        self.views += 1
        return int(seen)

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(features n×C float16 unit rows, probabilities n×K float16 rows summing to 1, counts)
        of the accumulator's n vertices; unseen vertices get zero rows."""
        return finish(self.features, self.probs, self.counts)


def finish(
    features: np.ndarray, probs: np.ndarray, counts: np.ndarray, block: int = 1 << 16
) -> tuple[np.ndarray, ...]:
    """Unit-normalise the feature sums and turn the probability sums into averages (float16),
    ``block`` rows at a time (no float32 copy of the whole)."""
    feats = np.empty(features.shape, np.float16)
    prob = np.empty(probs.shape, np.float16)
    for s in range(0, len(features), block):
        f, p = features[s : s + block], probs[s : s + block]
        norm = np.linalg.norm(f, axis=1, keepdims=True)
        feats[s : s + block] = np.divide(f, norm, out=np.zeros_like(f), where=norm > 0)
        total = p.sum(axis=1, keepdims=True)
        prob[s : s + block] = np.divide(p, total, out=np.zeros_like(p), where=total > 0)
    return feats, prob, counts.copy()


def vertex_passes(num_vertices: int, channels: int, budget: int = PASS_BYTES) -> list[tuple[int, int]]:
    """The vertex ranges ``(lo, hi)`` summed one pass at a time so that a pass's float32 sums of
    ``channels`` a vertex stay within ``budget`` bytes (one range for a mesh that fits)."""
    step = max(1, budget // (4 * max(channels, 1)))
    return [(lo, min(lo + step, num_vertices)) for lo in range(0, max(num_vertices, 1), step)]
