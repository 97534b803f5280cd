"""Point-cloud primitives of PointNet++: farthest point sampling, ball query, k-NN, gathering and
3-NN inverse-distance interpolation.

Every op is batched: points are ``(B, N, 3)`` float tensors, indices ``int64``; k-NN, 3-NN weights,
gather and interpolation also take a source of batch 1 shared by every target cloud. Each op has two
paths with the same results:

- ``native`` (CPU tensors): compiled code that does not bind to a torch version: ``fpsample``
  (bucket / KD-line FPS), and a grid ball query and a grid k-NN search compiled by numba;
- ``torch`` (any device, used on CUDA): dense distance computations in plain torch, chunked to
  bound memory.

``backend="auto"`` picks ``native`` for CPU tensors and ``torch`` otherwise. Distances that decide
membership (ball query, k-NN order, interpolation weights) are computed on both paths with the
same float32 formula ``dx*dx + dy*dy + dz*dz`` on the candidate pairs, so both paths agree
bit for bit on which points qualify. Index searches carry no gradient; only :func:`gather` and
:func:`interpolate` are differentiable (with respect to the features).
"""

from __future__ import annotations

import numpy as np
import torch

from jpseg.compiled import kernel

#: Tree height of fpsample's bucket FPS (the fastest of the heights tried).
FPS_TREE_HEIGHT = 5
#: Squared distances at or below this count as an exact hit in interpolation.
EXACT_HIT_D2 = 1e-10
#: Rows of centres per chunk on the dense torch path (bounds its memory to about 64 M floats).
_CHUNK_ELEMS = 64 * 1024 * 1024


def _use_native(xyz: torch.Tensor, backend: str) -> bool:
    if backend not in ("auto", "native", "torch"):
        raise ValueError(f"backend must be auto, native or torch, not {backend!r}")
    if backend == "native" and xyz.device.type != "cpu":
        raise ValueError("the native backend runs on CPU tensors only")
    return backend == "native" or (backend == "auto" and xyz.device.type == "cpu")


def _np32(t: torch.Tensor) -> np.ndarray:
    return np.ascontiguousarray(t.detach().cpu().numpy(), dtype=np.float32)


def _sq_dist(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Squared distances by the shared float32 formula; ``a`` (..., 3) and ``b`` (..., 3) broadcast."""
    dx = a[..., 0] - b[..., 0]
    dy = a[..., 1] - b[..., 1]
    dz = a[..., 2] - b[..., 2]
    return dx * dx + dy * dy + dz * dz


# --------------------------------------------------------------------------- farthest point sampling


def fps_start(points: np.ndarray) -> int:
    """The deterministic start of :func:`farthest_point_sample` for one cloud (N, 3).

    fpsample's bucket FPS builds a KD-line tree (height :data:`FPS_TREE_HEIGHT`) and starts at the
    point its tree orders first; that index is a fixed function of the coordinates and their
    order (not index 0, and not random). It is found by asking the same routine for one sample.
    """
    import fpsample

    pts = np.ascontiguousarray(points, dtype=np.float32)
    return int(fpsample.bucket_fps_kdline_sampling(pts, 1, h=_tree_height(len(pts)), start_idx=0)[0])


def _tree_height(n: int) -> int:
    return max(1, min(FPS_TREE_HEIGHT, int(np.log2(max(n, 2))) - 1))


def farthest_point_sample(
    xyz: torch.Tensor, npoint: int, start: int | None = None, backend: str = "auto"
) -> torch.Tensor:
    """Exact farthest point sampling: ``(B, N, 3)`` → ``(B, npoint)`` indices in pick order.

    Each next point maximises the squared distance to the points picked so far (ties: the lowest
    index on the torch path). ``start=None`` starts each cloud at :func:`fps_start` (deterministic,
    identical on both paths; the torch path asks fpsample for that one index on the CPU); an int
    starts every cloud there (the CPU path then runs fpsample's exact vanilla FPS, slower).
    When ``npoint > N`` the N-point order repeats cyclically. Exactly coincident points (windows
    drawn with replacement) tie; the two paths may then pick different copies of the same point,
    which changes indices but not coordinates or features.
    """
    b, n, _ = xyz.shape
    reps = 1
    if npoint > n:
        reps, npoint_all = -(-npoint // n), npoint
        npoint = n
    if _use_native(xyz, backend):
        import fpsample

        pts = _np32(xyz)
        out = np.empty((b, npoint), np.int64)
        for i in range(b):
            if start is None:
                out[i] = fpsample.bucket_fps_kdline_sampling(pts[i], npoint, h=_tree_height(n), start_idx=0)
            else:
                out[i] = fpsample.fps_sampling(pts[i], npoint, start_idx=int(start))
        idx = torch.from_numpy(out).to(xyz.device)
    else:
        if start is None:
            starts = [fps_start(p) for p in _np32(xyz)]
        else:
            starts = [int(start)] * b
        idx = fps_torch(xyz, npoint, torch.tensor(starts, device=xyz.device))
    if reps > 1:
        idx = idx.repeat(1, reps)[:, :npoint_all]
    return idx


@torch.no_grad()
def fps_torch(xyz: torch.Tensor, npoint: int, starts: torch.Tensor) -> torch.Tensor:
    """Plain-torch exact FPS (one loop step per sample, batched over clouds) from given starts."""
    b, n, _ = xyz.shape
    xyz = xyz.float()
    rows = torch.arange(b, device=xyz.device)
    idx = torch.empty((b, npoint), dtype=torch.int64, device=xyz.device)
    best = torch.full((b, n), float("inf"), device=xyz.device)
    far = starts.to(torch.int64)
    for i in range(npoint):
        idx[:, i] = far
        d = _sq_dist(xyz, xyz[rows, far][:, None, :])
        best = torch.minimum(best, d)
        far = torch.argmax(best, dim=1)
    return idx


# --------------------------------------------------------------------------- ball query


def ball_query(
    xyz: torch.Tensor, centres: torch.Tensor, radius: float, nsample: int, backend: str = "auto"
) -> torch.Tensor:
    """PointNet++ ball query: for each centre, the **first** ``nsample`` point indices in index
    order with squared distance < ``radius``², padded by repeating the first one found (index 0
    when none is within the radius). ``xyz`` (B, N, 3), ``centres`` (B, M, 3) → (B, M, nsample).

    As the original, this is not "k nearest": with points in random order the result is a random
    subset of the ball, so a large radius really does see its whole neighbourhood.
    """
    if _use_native(xyz, backend):
        return _ball_query_native(xyz, centres, radius, nsample)
    return _ball_query_torch(xyz, centres, radius, nsample)


@torch.no_grad()
def _ball_query_torch(xyz: torch.Tensor, centres: torch.Tensor, radius: float, nsample: int) -> torch.Tensor:
    b, n, _ = xyz.shape
    m = centres.shape[1]
    xyz, centres = xyz.float(), centres.float()
    r2 = torch.tensor(radius * radius, dtype=torch.float32)
    ar = torch.arange(n, device=xyz.device)
    out = torch.empty((b, m, nsample), dtype=torch.int64, device=xyz.device)
    chunk = max(1, _CHUNK_ELEMS // max(1, b * n))
    for s in range(0, m, chunk):
        d2 = _sq_dist(centres[:, s : s + chunk, None, :], xyz[:, None, :, :])
        key = torch.where(d2 < r2.to(d2.device), ar, n)
        k = min(nsample, n)
        first = torch.topk(key, k, dim=-1, largest=False, sorted=True).values
        out[:, s : s + chunk, :k] = first
        if k < nsample:
            out[:, s : s + chunk, k:] = n
    return _pad_first(out, n)


def _pad_first(idx: torch.Tensor, n: int) -> torch.Tensor:
    """Replace the "no point" marker ``n`` by the row's first index (0 when the row is empty)."""
    first = torch.where(idx[..., :1] == n, torch.zeros_like(idx[..., :1]), idx[..., :1])
    return torch.where(idx == n, first, idx)


def _ball_query_native(xyz: torch.Tensor, centres: torch.Tensor, radius: float, nsample: int) -> torch.Tensor:
    """:func:`_ball_grid` (compiled) on each cloud: the shared float32 test on the points of the
    27 grid cells around each centre, the lowest ``nsample`` indices kept."""
    b, n, _ = xyz.shape
    pts, ctr = _np32(xyz), _np32(centres)
    if not (np.isfinite(pts).all() and np.isfinite(ctr).all()):
        raise ValueError("ball query of non-finite coordinates")
    out = np.empty((b, centres.shape[1], nsample), np.int64)
    # a cell a little wider than the radius, so that rounding never puts a pair the float32 test
    # keeps two cells apart
    _ball_grid(pts, ctr, np.float32(radius * radius), radius * (1 + 1e-5) + 1e-7, out)
    return torch.from_numpy(out).to(xyz.device)


@kernel()
def _bucket(p, reach):
    """Points (n ≥ 1, 3) bucketed into a grid of cells at least ``reach`` wide and not many more
    than there are points (counting sort: ascending indices within a cell): ``(lo, size, dims,
    start, order)``, cell ``(x, y, z)`` = ``(x * dims[1] + y) * dims[2] + z`` holding the points
    ``order[start[cell]:start[cell + 1]]``."""
    n = p.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for a in range(3):
        lo[a], hi[a] = p[:, a].min(), p[:, a].max()
    volume = max((hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]), 1e-30)
    size = max(reach, (volume / max(n, 1)) ** (1.0 / 3.0))
    dims = np.empty(3, np.int64)
    for a in range(3):
        dims[a] = min(int((hi[a] - lo[a]) / size) + 1, 1 << 20)
    while dims[0] * dims[1] * dims[2] > 8 * n + 64:  # flat clouds: coarser cells
        size *= 2.0
        for a in range(3):
            dims[a] = min(int((hi[a] - lo[a]) / size) + 1, 1 << 20)
    cell = np.empty(n, np.int64)
    for j in range(n):
        cx = max(min(int((p[j, 0] - lo[0]) / size), dims[0] - 1), 0)
        cy = max(min(int((p[j, 1] - lo[1]) / size), dims[1] - 1), 0)
        cz = max(min(int((p[j, 2] - lo[2]) / size), dims[2] - 1), 0)
        cell[j] = (cx * dims[1] + cy) * dims[2] + cz
    start = np.zeros(dims[0] * dims[1] * dims[2] + 1, np.int64)
    for j in range(n):
        start[cell[j] + 1] += 1
    for c in range(1, len(start)):
        start[c] += start[c - 1]
    fill = start[:-1].copy()
    order = np.empty(n, np.int64)
    for j in range(n):
        order[fill[cell[j]]] = j
        fill[cell[j]] += 1
    return lo, size, dims, start, order


@kernel()
def _cell_of(q, lo, size, dims):
    """The grid cell of a point, each coordinate clamped into the grid (a far point converts too)."""
    g = np.empty(3, np.int64)
    for a in range(3):
        g[a] = int(min(max(np.floor((q[a] - lo[a]) / size), 0.0), dims[a] - 1.0))
    return g


@kernel()
def _ball_grid(pts, ctr, r2, reach, out) -> None:
    """Ball query of every cloud (:func:`_bucket`'s grid, cells at least ``reach`` wide):
    candidates from the 3×3×3 cells around each centre, kept when ``dx*dx + dy*dy + dz*dz < r2``
    in float32, the lowest ``nsample`` in ascending order padded by the first (0 when none)."""
    b, n = pts.shape[0], pts.shape[1]
    m, nsample = ctr.shape[1], out.shape[2]
    found = np.empty(n, np.int64)
    if n == 0:  # no points: every group is index 0, as on the torch path
        out[:] = 0
        return
    for i in range(b):
        p = pts[i]
        lo, size, dims, start, order = _bucket(p, reach)
        for c in range(m):
            q0, q1, q2 = ctr[i, c, 0], ctr[i, c, 1], ctr[i, c, 2]
            k = 0
            # the centre's cell (clamped first: a centre far outside the cloud still converts)
            g0 = int(min(max(np.floor((q0 - lo[0]) / size), -2.0), dims[0] + 1.0))
            g1 = int(min(max(np.floor((q1 - lo[1]) / size), -2.0), dims[1] + 1.0))
            g2 = int(min(max(np.floor((q2 - lo[2]) / size), -2.0), dims[2] + 1.0))
            for x in range(max(g0 - 1, 0), min(g0 + 1, dims[0] - 1) + 1):
                for y in range(max(g1 - 1, 0), min(g1 + 1, dims[1] - 1) + 1):
                    for z in range(max(g2 - 1, 0), min(g2 + 1, dims[2] - 1) + 1):
                        cid = (x * dims[1] + y) * dims[2] + z
                        for t in range(start[cid], start[cid + 1]):
                            j = order[t]
                            dx, dy, dz = q0 - p[j, 0], q1 - p[j, 1], q2 - p[j, 2]
                            if dx * dx + dy * dy + dz * dz < r2:
                                found[k] = j
                                k += 1
            if k > 64:
                found[:k] = np.sort(found[:k])
            else:  # insertion sort (each cell's run is ascending already)
                for u in range(1, k):
                    v, w = found[u], u - 1
                    while w >= 0 and found[w] > v:
                        found[w + 1] = found[w]
                        w -= 1
                    found[w + 1] = v
            first = found[0] if k else 0
            for u in range(nsample):
                out[i, c, u] = found[u] if u < k else first


# --------------------------------------------------------------------------- k nearest neighbours


def knn(
    xyz: torch.Tensor, queries: torch.Tensor, k: int, backend: str = "auto"
) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``k`` nearest points of ``xyz`` (B, N, 3) to each query (B, M, 3), nearest first:
    ``(indices (B, M, k) int64, squared distances (B, M, k) float32)``; requires ``k <= N``.
    ``xyz`` of batch 1 is shared by every query cloud (one search structure for all)."""
    if xyz.shape[0] not in (1, queries.shape[0]):
        raise ValueError(f"knn of {queries.shape[0]} query clouds in {xyz.shape[0]} point clouds")
    if k > xyz.shape[1]:
        raise ValueError(f"k={k} neighbours requested from {xyz.shape[1]} points")
    if _use_native(xyz, backend):
        return _knn_native(xyz, queries, k)
    return _knn_torch(xyz, queries, k)


@torch.no_grad()
def _knn_torch(xyz: torch.Tensor, queries: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    b, m = queries.shape[:2]
    n = xyz.shape[1]
    xyz, queries = xyz.float(), queries.float()
    idx = torch.empty((b, m, k), dtype=torch.int64, device=xyz.device)
    d2 = torch.empty((b, m, k), dtype=torch.float32, device=xyz.device)
    chunk = max(1, _CHUNK_ELEMS // max(1, b * n))
    for s in range(0, m, chunk):
        d = _sq_dist(queries[:, s : s + chunk, None, :], xyz[:, None, :, :])
        v, j = torch.topk(d, k, dim=-1, largest=False, sorted=True)
        idx[:, s : s + chunk], d2[:, s : s + chunk] = j, v
    return idx, d2


def _knn_native(xyz: torch.Tensor, queries: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`_knn_grid` (compiled): one grid per point cloud (one for all when it is shared)."""
    pts, qry = _np32(xyz), _np32(queries)
    if not (np.isfinite(pts).all() and np.isfinite(qry).all()):
        raise ValueError("k nearest neighbours of non-finite coordinates")
    idx = np.empty((*qry.shape[:2], k), np.int64)
    d2 = np.empty(idx.shape, np.float32)
    _knn_grid(pts, qry, idx, d2)
    dev = xyz.device
    return torch.from_numpy(idx).to(dev), torch.from_numpy(d2).to(dev)


@kernel()
def _knn_grid(pts, qry, out_idx, out_d2) -> None:
    """The k nearest points of every query by the shared float32 squared distance (ties: the
    lower index first), nearest first: cells of :func:`_bucket`'s grid visited ring by ring
    (Chebyshev distance r from the query's clamped cell) until the k-th best is nearer than
    anything a further ring can hold (a point r + 1 rings out is at least r cells away)."""
    k = out_idx.shape[2]
    best_d = np.empty(k, np.float32)
    best_i = np.empty(k, np.int64)
    for i in range(qry.shape[0]):
        p = pts[0] if pts.shape[0] == 1 else pts[i]
        if i == 0 or pts.shape[0] > 1:  # (a shared cloud: one grid for every query cloud)
            lo, size, dims, start, order = _bucket(p, 0.0)
        last_ring = max(dims[0], max(dims[1], dims[2]))
        for c in range(qry.shape[1]):
            q = qry[i, c]
            g = _cell_of(q, lo, size, dims)
            best_d[:] = np.inf
            best_i[:] = -1
            found = 0
            for r in range(last_ring + 1):
                for x in range(max(g[0] - r, 0), min(g[0] + r, dims[0] - 1) + 1):
                    for y in range(max(g[1] - r, 0), min(g[1] + r, dims[1] - 1) + 1):
                        # inside the ring's x-y square only its two z faces are new
                        step = 1 if max(abs(x - g[0]), abs(y - g[1])) == r else max(2 * r, 1)
                        for z in range(g[2] - r, g[2] + r + 1, step):
                            if z < 0 or z >= dims[2]:
                                continue
                            cid = (x * dims[1] + y) * dims[2] + z
                            for t in range(start[cid], start[cid + 1]):
                                j = order[t]
                                dx, dy, dz = q[0] - p[j, 0], q[1] - p[j, 1], q[2] - p[j, 2]
                                d = dx * dx + dy * dy + dz * dz
                                if d < best_d[k - 1] or (d == best_d[k - 1] and j < best_i[k - 1]):
                                    u = k - 1
                                    while u > 0 and (
                                        d < best_d[u - 1] or (d == best_d[u - 1] and j < best_i[u - 1])
                                    ):
                                        best_d[u], best_i[u] = best_d[u - 1], best_i[u - 1]
                                        u -= 1
                                    best_d[u], best_i[u] = d, j
                                    found += 1
                reach = r * size  # (float32 rounding of a squared distance: well inside 1e-5)
                if found >= k and best_d[k - 1] < reach * reach * (1.0 - 1e-5):
                    break
            out_idx[i, c] = best_i
            out_d2[i, c] = best_d


# --------------------------------------------------------------------------- gather and interpolate


def flat_index(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """Indices into ``values.reshape(-1, C)``: per-cloud offsets, none for a shared (batch 1) cloud."""
    b, n, _ = values.shape
    if b == 1:
        return idx
    if idx.shape[0] != b:
        raise ValueError(f"indices of {idx.shape[0]} clouds into {b} clouds")
    return idx + (torch.arange(b, device=idx.device) * n).view(b, *([1] * (idx.dim() - 1)))


def gather(values: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """``values`` (B, N, C) at ``idx`` (B, *S) → (B, *S, C); differentiable in ``values``.
    ``values`` of batch 1 is shared by every index cloud."""
    # embedding is torch's fastest row gather on the CPU (and an index_select on CUDA)
    return torch.nn.functional.embedding(flat_index(values, idx), values.reshape(-1, values.shape[-1]))


def three_nn_weights(
    target: torch.Tensor, source: torch.Tensor, backend: str = "auto"
) -> tuple[torch.Tensor, torch.Tensor]:
    """The 3 nearest source points of each target point and their inverse squared distance
    weights (PointNet++: w ∝ 1 / max(d², 1e-10), summing to 1): ``(idx (B, Nt, 3), w (B, Nt, 3))``.

    An exact hit (d² ≤ :data:`EXACT_HIT_D2`) gets weight 1 and its neighbours 0, so a target that
    is also a source copies the source's features exactly. Fewer than 3 sources are used as
    available (the missing neighbours repeat the nearest with weight 0). A ``source`` of batch 1
    is shared by every target cloud.
    """
    ns = source.shape[1]
    k = min(3, ns)
    idx, d2 = knn(source, target, k, backend=backend)
    inv = 1.0 / d2.clamp_min(EXACT_HIT_D2)
    exact = d2[..., :1] <= EXACT_HIT_D2
    inv = torch.where(exact, torch.zeros_like(inv), inv)
    inv[..., :1] = torch.where(exact, torch.ones_like(inv[..., :1]), inv[..., :1])
    w = inv / inv.sum(dim=-1, keepdim=True)
    if k < 3:
        idx = torch.cat([idx, idx[..., :1].expand(*idx.shape[:-1], 3 - k)], dim=-1)
        w = torch.cat([w, torch.zeros_like(w[..., :1]).expand(*w.shape[:-1], 3 - k)], dim=-1)
    return idx, w


def interpolate(features: torch.Tensor, idx: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """Weighted sum of source ``features`` (B, Ns, C) at ``idx``/``weight`` (B, Nt, 3) → (B, Nt, C);
    ``features`` of batch 1 is shared by every target cloud."""
    b, nt, k = idx.shape
    c = features.shape[-1]
    # one fused gather-and-weight pass (several times faster than gather + bmm on the CPU)
    out = torch.nn.functional.embedding_bag(
        flat_index(features, idx).reshape(b * nt, k),
        features.reshape(-1, c),
        per_sample_weights=weight.to(features.dtype).reshape(b * nt, k),
        mode="sum",
    )
    return out.view(b, nt, c)
