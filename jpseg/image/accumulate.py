"""Pixel features → vertex features (paper section 3.1, the "back-projection").

For every view, each hit pixel's 256-d feature, bilinearly upsampled from the network's
1/4-resolution map and L2-normalised per pixel (as the original code), goes to the three vertices of
the triangle its ray hit, weighted by the barycentric weights; sums run over **all** pixels of all
views (the original lost repeated vertices within a batch); each vertex's sum is finally
unit-normalised. Vertices no pixel saw keep zeros, and a view count records how many views saw each
vertex. Softmax class probabilities are accumulated the same way (without the per-pixel
normalisation) and averaged, for the 2D-only "DeepLab" baseline.

Speed: the full-resolution 256-channel map is never built. Bilinear upsampling and barycentric
weights compose into one sparse linear map from low-resolution feature pixels to vertices
(:func:`view_map`); the per-pixel L2 norm of the upsampled feature comes from dot products of
neighbouring low-resolution features (:func:`pixel_norms`). Pixels of one triangle inside one
bilinear cell are merged first, then the sparse matrix sums the remaining repeated
(vertex, feature pixel) pairs, so a view costs one small sparse-dense product.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import scipy.sparse as sp
import torch
import torch.nn.functional as F

#: The per-pixel normalisation divides by ``max(norm, NORM_EPS)`` (torch's ``F.normalize``).
NORM_EPS = 1e-12


@dataclass(frozen=True)
class AxisTaps:
    """Bilinear upsampling along one axis, as ``F.interpolate(mode="bilinear", align_corners=False)``:
    output index ``i`` reads input ``lo[i]`` with weight ``1 - frac[i]`` and ``lo[i] + 1`` with
    ``frac[i]``, indices into the input padded by one replicated sample at the end."""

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


def padded_features(features: torch.Tensor) -> torch.Tensor:
    """(C, h, w) → channels-last (h + 1, w + 1, C) float32 with the last row and column replicated,
    so every bilinear cell ``(y, x)`` reads its four corners at ``(y|y+1, x|x+1)`` without clamping,
    and the rows of ``reshape(-1, C)`` are the columns' values of the sparse map."""
    c, h, w = features.shape
    padded = torch.empty(h + 1, w + 1, c, dtype=torch.float32)
    padded[:h, :w] = features.permute(1, 2, 0)  # a plain copy when the network ran channels-last
    padded[:h, w] = padded[:h, w - 1]
    padded[h] = padded[h - 1]
    return padded


def gram_coefficients(ly: torch.Tensor, lx: torch.Tensor) -> torch.Tensor:
    """(P, 10) float32 weights of the 10 Gram terms of :func:`cell_gram` in a pixel's squared norm,
    for bilinear fractions ``(ly, lx)``: the products ``a_j a_k`` of its corner weights."""
    ly, lx = ly.double(), lx.double()
    a00, a01, a10, a11 = (1 - ly) * (1 - lx), (1 - ly) * lx, ly * (1 - lx), ly * lx
    return torch.stack([a00 * a00, a01 * a01, a10 * a10, a11 * a11, 2 * a00 * a01, 2 * a10 * a11,
                        2 * a00 * a10, 2 * a01 * a11, 2 * a00 * a11, 2 * a01 * a10], dim=1).float()  # fmt: skip


def cell_gram(padded: torch.Tensor) -> torch.Tensor:
    """(h·w, 10) dot products of each bilinear cell's corners 00, 01, 10, 11 (from channels-last
    :func:`padded_features`): the four squared norms, then 00·01, 10·11, 00·10, 01·11, 00·11, 01·10.
    Five products of shifted maps give all ten."""
    p = padded
    dot = torch.linalg.vecdot
    sq = dot(p, p)  # (h+1, w+1)
    right = dot(p[:, :-1], p[:, 1:])  # (h+1, w): ⟨F[y,x], F[y,x+1]⟩
    down = dot(p[:-1], p[1:])  # (h, w+1): ⟨F[y,x], F[y+1,x]⟩
    diag = dot(p[:-1, :-1], p[1:, 1:])  # ⟨F[y,x], F[y+1,x+1]⟩
    anti = dot(p[:-1, 1:], p[1:, :-1])  # ⟨F[y,x+1], F[y+1,x]⟩
    return torch.stack([
        sq[:-1, :-1], sq[:-1, 1:], sq[1:, :-1], sq[1:, 1:],
        right[:-1], right[1:], down[:, :-1], down[:, 1:], diag, anti,
    ], dim=-1).reshape(-1, 10)  # fmt: skip


def pixel_norms(padded: torch.Tensor, cells: torch.Tensor, coefficients: torch.Tensor) -> torch.Tensor:
    """L2 norms of the bilinearly upsampled features of pixels in cells ``cells``
    (``y0·w + x0``) with :func:`gram_coefficients` ``coefficients``:
    ``‖Σ a_j F_j‖² = Σ_j Σ_k a_j a_k ⟨F_j, F_k⟩``, so no full-resolution map is built."""
    terms = cell_gram(padded)[cells]
    return (terms * coefficients).sum(1).clamp_min(0.0).sqrt()


@dataclass(frozen=True)
class PixelGrid:
    """What only the image and feature-map sizes decide, computed once per size pair: the pixels
    ordered by bilinear cell (row-major inside a cell), and for each, in that order, its padded-grid
    corner-00 index ``cell``, its cell index ``gram_cell``, its 4 bilinear corner weights and its
    10 Gram coefficients."""

    order: torch.Tensor
    cell: torch.Tensor
    gram_cell: torch.Tensor
    corner: torch.Tensor
    coefficients: torch.Tensor


@lru_cache(maxsize=4)
def pixel_grid(height: int, width: int, low_h: int, low_w: int) -> PixelGrid:
    ty, tx = axis_taps(height, low_h), axis_taps(width, low_w)
    cell = (ty.lo[:, None] * (low_w + 1) + tx.lo[None, :]).ravel()
    order = torch.from_numpy(np.argsort(cell, kind="stable"))
    row, col = order // width, order % width
    y0, x0 = torch.tensor(ty.lo)[row], torch.tensor(tx.lo)[col]  # (copies of the read-only cached taps)
    ly, lx = torch.tensor(ty.frac)[row], torch.tensor(tx.frac)[col]
    corner = torch.stack([(1 - ly) * (1 - lx), (1 - ly) * lx, ly * (1 - lx), ly * lx], dim=1).float()
    return PixelGrid(order, y0 * (low_w + 1) + x0, y0 * low_w + x0, corner, gram_coefficients(ly, lx))


@dataclass
class ViewMap:
    """One view's sparse linear map from padded low-resolution feature pixels to the vertices it saw.

    Row ``r`` belongs to vertex ``vertices[r]``; ``feature_weights`` carry the per-pixel
    normalisation, ``prob_weights`` do not (same sparsity pattern, CSR ``indptr``/``indices``).
    """

    vertices: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    feature_weights: np.ndarray
    prob_weights: np.ndarray
    num_columns: int

    def apply(self, values: torch.Tensor, weights: np.ndarray) -> torch.Tensor:
        """``M @ values`` for channels-last padded ``values`` (h + 1, w + 1, C) → (rows, C)."""
        dense = values.reshape(-1, values.shape[-1])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "sparse CSR support is in beta"
            matrix = torch.sparse_csr_tensor(
                torch.from_numpy(self.indptr), torch.from_numpy(self.indices),
                torch.from_numpy(weights), size=(len(self.vertices), self.num_columns),
                check_invariants=False,
            )  # fmt: skip
            return matrix @ dense


def view_map(triangle: np.ndarray, bary: np.ndarray, faces: torch.Tensor, low_shape: tuple[int, int],
             padded: torch.Tensor | None, num_vertices: int) -> ViewMap:  # fmt: skip
    """The sparse map of one view from ``triangle`` (H, W) hit faces (−1 miss), ``bary`` (H, W, 3)
    and ``faces`` (F, 3) int64, to a feature map of ``low_shape``; ``padded`` is that map (see
    :func:`padded_features`) whose per-pixel norms the feature weights divide by (``None``: ones)."""
    height, width = triangle.shape
    low_h, low_w = low_shape
    num_columns = (low_h + 1) * (low_w + 1)
    grid = pixel_grid(height, width, low_h, low_w)
    tri = torch.from_numpy(triangle.reshape(-1))[grid.order]
    keep = torch.nonzero(tri >= 0).ravel()
    if len(keep) == 0:
        empty = np.zeros(0, np.float32)
        return ViewMap(np.zeros(0, np.int64), np.zeros(1, np.int32), np.zeros(0, np.int32), empty, empty,
                       num_columns)  # fmt: skip
    pix, tri, cell, corner = grid.order[keep], tri[keep], grid.cell[keep], grid.corner[keep]
    b = torch.from_numpy(bary.reshape(-1, 3))[pix].float()
    if padded is None:
        scaled = b
    else:
        norms = pixel_norms(padded, grid.gram_cell[keep], grid.coefficients[keep])
        scaled = b / norms.clamp_min(NORM_EPS)[:, None]
    # per pixel: vertex k × corner j weights, with (feature) and without (probability) normalisation
    weights = (torch.cat([scaled, b], dim=1)[:, :, None] * corner[:, None, :]).reshape(len(pix), 24)
    # merge runs of pixels with the same (triangle, cell): same 3 vertices and 4 feature pixels
    start = torch.ones(len(pix), dtype=torch.bool)
    start[1:] = (tri[1:] != tri[:-1]) | (cell[1:] != cell[:-1])
    first = torch.nonzero(start).ravel()
    lengths = torch.diff(first, append=torch.tensor([len(pix)]))
    summed = torch.segment_reduce(weights, "sum", lengths=lengths, axis=0).reshape(-1, 2, 12)
    rows = faces[tri[first]].repeat_interleave(4, dim=1).reshape(-1)  # vertex k for corner j
    cols = (cell[first][:, None] + torch.tensor([0, 1, low_w + 1, low_w + 2])).repeat(1, 3).reshape(-1)
    # compact the rows to the vertices this view saw
    seen = torch.zeros(num_vertices, dtype=torch.bool)
    seen[rows] = True
    vertices = torch.nonzero(seen).ravel()
    local = torch.cumsum(seen, 0) - 1
    # one CSR build sums both weight sets: features ride in the real part, probabilities in the imaginary
    data = torch.complex(summed[:, 0].reshape(-1), summed[:, 1].reshape(-1)).numpy()
    matrix = sp.csr_matrix((data, (local[rows].numpy(), cols.numpy())), shape=(len(vertices), num_columns))
    return ViewMap(
        vertices=vertices.numpy(), indptr=matrix.indptr, indices=matrix.indices.astype(matrix.indptr.dtype, copy=False),
        feature_weights=np.ascontiguousarray(matrix.data.real), prob_weights=np.ascontiguousarray(matrix.data.imag),
        num_columns=num_columns,
    )  # fmt: skip


class VertexAccumulator:
    """Sums view after view into per-vertex features, class probabilities and view counts."""

    def __init__(self, num_vertices: int, faces: np.ndarray, feature_channels: int, num_classes: int):
        self.num_vertices = int(num_vertices)
        self.faces = torch.from_numpy(np.asarray(faces, dtype=np.int64))
        self.features = np.zeros((self.num_vertices, feature_channels), dtype=np.float32)
        self.probs = np.zeros((self.num_vertices, num_classes), dtype=np.float32)
        self.counts = np.zeros(self.num_vertices, dtype=np.int32)
        self.views = 0

    def add(self, triangle: np.ndarray, bary: np.ndarray, features: torch.Tensor,
            probs: torch.Tensor | None = None) -> int:  # fmt: skip
        """Add one view: hits (H, W) and (H, W, 3), features (C, h, w), probabilities (K, h, w).
        Returns the number of vertices the view saw."""
        feats = padded_features(features)
        vmap = view_map(triangle, bary, self.faces, tuple(features.shape[1:]), feats, self.num_vertices)
        index = vmap.vertices  # unique, so fancy-index += adds every row once (torch's index_add_ is slower)
        if len(index):
            self.features[index] += vmap.apply(feats, vmap.feature_weights).numpy()
            if probs is not None:
                self.probs[index] += vmap.apply(padded_features(probs), vmap.prob_weights).numpy()
        self.counts[vmap.vertices] += 1
        self.views += 1
        return len(vmap.vertices)

    def result(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(features N×C float16 unit rows, probabilities N×K float16 rows summing to 1, counts);
        unseen vertices get zero rows."""
        return finish(self.features, self.probs, self.counts)


def finish(features: np.ndarray, probs: np.ndarray, counts: np.ndarray) -> tuple[np.ndarray, ...]:
    """Unit-normalise the feature sums and turn the probability sums into averages (float16)."""
    norm = np.linalg.norm(features, axis=1, keepdims=True)
    feats = np.divide(features, norm, out=np.zeros_like(features), where=norm > 0)
    total = probs.sum(axis=1, keepdims=True)
    prob = np.divide(probs, total, out=np.zeros_like(probs), where=total > 0)
    return feats.astype(np.float16), prob.astype(np.float16), counts.copy()


def dense_view_sums(triangle: np.ndarray, bary: np.ndarray, faces: np.ndarray, features: torch.Tensor,
                    num_vertices: int) -> np.ndarray:  # fmt: skip
    """The direct reference for one view: upsample to full resolution, L2-normalise every pixel,
    scatter-add ``bary · feature`` into the three vertices. (N, C) float64 sums.

    This materialises H×W×C floats; it exists to check and benchmark :class:`VertexAccumulator`."""
    height, width = triangle.shape
    up = F.interpolate(features[None].float(), size=(height, width), mode="bilinear", align_corners=False)[0]
    up = F.normalize(up, dim=0, eps=NORM_EPS).reshape(up.shape[0], -1).T
    hit = torch.from_numpy(triangle.ravel() >= 0)
    tri = torch.from_numpy(triangle.ravel()[hit.numpy()])
    b = torch.from_numpy(bary.reshape(-1, 3)[hit.numpy()]).double()
    pix = up[hit].double()
    out = torch.zeros(num_vertices, up.shape[1], dtype=torch.float64)
    face_t = torch.from_numpy(np.asarray(faces, dtype=np.int64))
    for k in range(3):
        out.index_add_(0, face_t[tri, k], b[:, k : k + 1] * pix)
    return out.numpy()
