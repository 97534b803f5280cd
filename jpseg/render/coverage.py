"""Which vertices a view sees, which candidate views are usable, and greedy coverage selection.

A view *sees* the three vertices of every face one of its rays hits. A candidate is valid when more
than half of its pixels hit at a depth over 0.5 m (the reference's "insufficient context" rule)
and at most half of its hits are back faces (a camera inside an object or outside the room sees
mostly the backs of faces).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from jpseg.render.cameras import scale_intrinsic
from jpseg.render.raycast import Hits, RayCaster, pinhole_rays

MIN_DEPTH = 0.5  # metres
MIN_HIT_FRACTION = 0.5
MAX_BACK_FRACTION = 0.5


class VertexMarker:
    """Collects the vertices seen by hits, with one reusable (N,) mask."""

    def __init__(self, faces: np.ndarray, num_vertices: int):
        self.faces = np.asarray(faces)
        self._mask = np.zeros(num_vertices, dtype=bool)

    def seen(self, hits: Hits) -> np.ndarray:
        """Sorted int32 ids of the vertices of the faces hit."""
        tri = hits.triangle.ravel()
        self._mask[np.take(self.faces, tri[tri >= 0], axis=0)] = True
        ids = np.flatnonzero(self._mask).astype(np.int32)
        self._mask[ids] = False
        return ids


def back_facing(hits: Hits, directions: np.ndarray) -> np.ndarray:
    """Mask of the hits whose face normal points away from the camera (the ray hits its back)."""
    return hits.hit & (np.einsum("...c,...c->...", hits.normal, directions) > 0)


@dataclass
class CandidateScores:
    """Per candidate: fraction of pixels hit beyond :data:`MIN_DEPTH`, fraction of hits that are back
    faces, validity, and the vertices seen (an empty array for invalid candidates)."""

    depth_fraction: np.ndarray
    back_fraction: np.ndarray
    valid: np.ndarray
    seen: list[np.ndarray]

    @property
    def invalid_depth(self) -> int:
        return int((self.depth_fraction <= MIN_HIT_FRACTION).sum())

    @property
    def invalid_back_faces(self) -> int:
        return int(((self.depth_fraction > MIN_HIT_FRACTION) & ~self.valid).sum())


def score_candidates(
    caster: RayCaster,
    intrinsic: np.ndarray,
    poses: np.ndarray,
    width: int,
    height: int,
    scale: int = 4,
    batch: int = 16,
    advance: Callable[..., None] = lambda n=1, **f: None,
) -> CandidateScores:
    """Cast every candidate at ``1/scale`` of the image size (width, height) and score it."""
    w, h = max(1, width // scale), max(1, height // scale)
    k = scale_intrinsic(intrinsic, (width, height), (w, h))
    marker = VertexMarker(caster.faces, len(caster.vertices))
    n = len(poses)
    depth_fraction = np.zeros(n)
    back_fraction = np.zeros(n)
    seen: list[np.ndarray] = []
    for start in range(0, n, batch):
        stop = min(n, start + batch)
        rays = pinhole_rays(k, poses[start:stop], w, h)
        hits = caster.cast_rays(rays)
        num_hits = hits.hit.sum(axis=(1, 2))
        # a ray that hits nothing counts as depth 0, as in the paper and the authors' code
        depth_fraction[start:stop] = (hits.hit & (hits.depth > MIN_DEPTH)).mean(axis=(1, 2))
        back = back_facing(hits, rays[..., 3:]).sum(axis=(1, 2))
        back_fraction[start:stop] = np.where(num_hits > 0, back / np.maximum(num_hits, 1), 0.0)
        for j in range(stop - start):
            i = start + j
            ok = depth_fraction[i] > MIN_HIT_FRACTION and back_fraction[i] <= MAX_BACK_FRACTION
            view = Hits(hits.triangle[j], hits.bary[j], hits.depth[j], hits.normal[j])
            seen.append(marker.seen(view) if ok else np.zeros(0, np.int32))
        advance(stop - start)
    valid = (depth_fraction > MIN_HIT_FRACTION) & (back_fraction <= MAX_BACK_FRACTION)
    return CandidateScores(depth_fraction, back_fraction, valid, seen)


def greedy_coverage(
    seen: list[np.ndarray],
    num_vertices: int,
    max_views: int | None = None,
    coverage: float | None = None,
    reveal: Callable[[int, int], np.ndarray] | None = None,
) -> tuple[list[int], list[int]]:
    """Greedy set cover: first the view seeing the most vertices, then repeatedly the one adding the
    most unseen vertices, until none adds any, ``max_views`` are chosen, or the vertices covered
    reach a ``coverage`` fraction of all. Returns (chosen indices in pick order, gain of each).

    ``reveal(i, gain)``, if given, is called on each pick and returns the vertices view ``i`` really
    sees (rendered at full size); they are covered too. Without it, a vertex that a coarse ray grid
    happens to miss in a chosen view would later count as new for every other view that samples
    it, and the greedy would go on picking views that add nothing real.

    Lazy evaluation: a view's gain only shrinks as vertices get covered, so a stale gain is an upper
    bound and only the current leader needs recomputing. Ties go to the lowest index, exactly as a
    greedy that recomputes every gain.
    """
    covered = np.zeros(num_vertices, dtype=bool)
    bounds = np.array([len(s) for s in seen], dtype=np.int64)
    order: list[int] = []
    gains: list[int] = []
    target = None if coverage is None else coverage * num_vertices
    while (max_views is None or len(order) < max_views) and (target is None or covered.sum() < target):
        while True:
            i = int(np.argmax(bounds)) if len(bounds) else 0
            if not len(bounds) or bounds[i] <= 0:
                return order, gains
            gain = int(np.count_nonzero(~covered[seen[i]]))
            bounds[i] = gain
            if int(np.argmax(bounds)) == i:  # fresh and still first: the plain greedy's pick
                break
        if gain == 0:
            break
        covered[seen[i]] = True
        if reveal is not None:
            covered[reveal(i, gain)] = True
        order.append(i)
        gains.append(gain)
        bounds[i] = -1
    return order, gains
