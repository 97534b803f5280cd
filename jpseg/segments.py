"""The over-segmentation of a mesh into small surface patches, as ScanNet's Segmentator builds the
``segs.json`` of every scan, and labels voted per patch.

Felzenszwalb and Huttenlocher's graph segmentation on the mesh's edges: an edge weighs
``1 - n_a · n_b`` (the angle between its vertices' normals), squared where the surface is convex
there (so convex creases split less than concave ones); edges are merged in ascending weight while
the weight is within each side's internal difference plus ``k / size``; then any patch of fewer
than ``min_vertices`` vertices joins its neighbour. ScanNet's parameters (``kThresh`` 0.01,
``segMinVerts`` 20) are the defaults. A point cloud, with no edges of its own, takes the edges to
each point's nearest neighbours.

Patches follow the creases between surfaces: a wall meets a table, a seat meets its back. Voting a
label per patch (the class whose summed probability over the patch's vertices is highest) gives
every vertex of a patch one label, as ScanNet's annotators labelled the patches.
"""

from __future__ import annotations

import numpy as np

from jpseg.compiled import kernel

#: ScanNet's Segmentator parameters (its file name says ``0.010000``)
K_THRESHOLD = 0.01
MIN_VERTICES = 20
#: neighbours each point of a point cloud is joined to
CLOUD_NEIGHBOURS = 8
#: edges weighed at a time
EDGE_BLOCK = 1 << 20


def mesh_edges(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The unique undirected edges (E, 2) int64 of the faces; of a point cloud (no faces), the edges
    to each point's :data:`CLOUD_NEIGHBOURS` nearest neighbours."""
    if len(faces):
        f = np.asarray(faces, np.int64)
        e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    else:
        from scipy.spatial import cKDTree

        k = min(CLOUD_NEIGHBOURS + 1, len(vertices))
        _, near = cKDTree(vertices).query(vertices, k)
        near = np.asarray(near).reshape(len(vertices), -1)
        e = np.stack([np.repeat(np.arange(len(vertices)), k), near.ravel()], 1)
    e = np.sort(e, axis=1)
    e = e[e[:, 0] != e[:, 1]]
    n = max(len(vertices), 1)  # (a, b) as one key a·n + b: one 1-D sort, same order as by rows
    keys = np.unique(e[:, 0] * n + e[:, 1])
    return np.stack(np.divmod(keys, n), axis=1)


def over_segmentation(
    vertices: np.ndarray,
    faces: np.ndarray,
    normals: np.ndarray,
    k: float = K_THRESHOLD,
    min_vertices: int = MIN_VERTICES,
) -> np.ndarray:
    """A patch id per vertex (N,) int64: the union-find root vertex of its patch, as ScanNet's
    ``segIndices`` (ids lie in [0, N) but are not contiguous)."""
    v = np.asarray(vertices, np.float64)
    n = np.asarray(normals, np.float64)
    e = mesh_edges(v, faces)
    a, b = np.ascontiguousarray(e[:, 0]), np.ascontiguousarray(e[:, 1])
    del e
    w = np.empty(len(a))
    for s in range(0, len(a), EDGE_BLOCK):  # (by blocks: no (E, 3) temporaries)
        ea, eb = a[s : s + EDGE_BLOCK], b[s : s + EDGE_BLOCK]
        na = n[ea]
        ws = 1.0 - np.einsum("ij,ij->i", na, n[eb])
        convex = np.einsum("ij,ij->i", na, v[eb] - v[ea]) < 0  # b lies below a's tangent plane
        w[s : s + EDGE_BLOCK] = np.where(convex, ws * ws, ws)
    return _felzenszwalb(len(v), a, b, w, float(k), int(min_vertices))


def vote(scores: np.ndarray, patches: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Per vertex, the class (column of ``scores``, (N, C)) whose scores summed over the vertex's
    patch are highest (the lowest class on a tie); a patch whose scores are all zero (no window saw
    it) keeps ``fallback``'s labels."""
    _, index = np.unique(patches, return_inverse=True)
    sums = np.zeros((int(index.max()) + 1, scores.shape[1]), np.float64)
    for c in range(scores.shape[1]):
        sums[:, c] = np.bincount(index, np.asarray(scores[:, c], np.float64), len(sums))
    voted = sums.argmax(axis=1)[index]
    return np.where(sums.max(axis=1)[index] > 0, voted, fallback)


@kernel()
def _root(parent: np.ndarray, x: int) -> int:
    root = x
    while parent[root] != root:
        root = parent[root]
    while parent[x] != root:  # path compression
        parent[x], x = root, parent[x]
    return root


@kernel()
def _felzenszwalb(
    n: int, a: np.ndarray, b: np.ndarray, w: np.ndarray, k: float, min_vertices: int
) -> np.ndarray:
    parent = np.arange(n)
    size = np.ones(n, np.int64)
    inner = np.full(n, k)  # internal difference + k / size of each patch, kept at its root
    order = np.argsort(w, kind="mergesort")
    for i in order:
        ra, rb = _root(parent, a[i]), _root(parent, b[i])
        if ra != rb and w[i] <= inner[ra] and w[i] <= inner[rb]:
            if size[ra] < size[rb]:
                ra, rb = rb, ra
            parent[rb] = ra
            size[ra] += size[rb]
            inner[ra] = w[i] + k / size[ra]
    for i in order:  # patches too small to keep join their neighbour across their lightest edge
        ra, rb = _root(parent, a[i]), _root(parent, b[i])
        if ra != rb and (size[ra] < min_vertices or size[rb] < min_vertices):
            if size[ra] < size[rb]:
                ra, rb = rb, ra
            parent[rb] = ra
            size[ra] += size[rb]
    out = np.empty(n, np.int64)
    for i in range(n):
        out[i] = _root(parent, i)
    return out
