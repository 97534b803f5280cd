"""The over-segmentation of a mesh (ScanNet's segmentator's graph segmentation) and labels voted per patch."""

from __future__ import annotations

import numpy as np
from helpers import grid_mesh

from jpseg.geometry import vertex_normals
from jpseg.segments import mesh_edges, over_segmentation, vote


def corner(n: int = 20) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 2 × 2 m floor and a 2 m wall rising from its edge y = 0, each a grid of n × n vertices (not
    welded, so the crease is where the vertices' normals turn), and which part each vertex is in."""
    v, f, _ = grid_mesh(n, n)
    v = v * (2.0 / v[:, :2].max())
    floor = np.stack([v[:, 0], v[:, 1], np.zeros(len(v))], 1)
    wall = np.stack([v[:, 0], np.zeros(len(v)), v[:, 1]], 1)
    faces = np.concatenate([f, f[:, ::-1] + len(v)])  # the wall faces +y, into the room
    part = np.repeat([0, 1], len(v))
    return np.concatenate([floor, wall]).astype(np.float32), faces, part


def test_patches_stop_at_the_crease_and_hold_at_least_the_minimum() -> None:
    v, f, part = corner()
    patches = over_segmentation(v, f, vertex_normals(v, f))
    for p in np.unique(patches):
        assert len(np.unique(part[patches == p])) == 1  # no patch crosses from floor to wall
    _, sizes = np.unique(patches, return_counts=True)
    assert sizes.min() >= 20
    assert set(np.unique(patches)) <= set(range(len(v)))  # ids: root vertex indices, as ScanNet's


def test_a_bent_plane_splits_where_it_bends_and_a_flat_one_stays_whole() -> None:
    v, f, _ = grid_mesh(30, 30)
    v = v * (3.0 / v[:, :2].max())
    flat = over_segmentation(v, f, vertex_normals(v, f))
    assert len(np.unique(flat)) == 1
    bent = v.copy()
    bent[:, 2] = np.where(v[:, 0] > 1.5, (v[:, 0] - 1.5) * 1.0, 0.0)  # a 45 degree fold at x = 1.5
    patches = over_segmentation(bent, f, vertex_normals(bent, f))
    far = [patches[v[:, 0] < 1.0], patches[v[:, 0] > 2.0]]
    assert len(np.unique(far[0])) == 1 and len(np.unique(far[1])) == 1 and far[0][0] != far[1][0]


def test_point_clouds_join_each_point_to_its_neighbours() -> None:
    v, _, _ = corner()
    e = mesh_edges(v, np.zeros((0, 3), np.int64))
    assert (e[:, 0] < e[:, 1]).all() and len(np.unique(e, axis=0)) == len(e)
    assert len(e) >= len(v) * 4  # 8 neighbours each, shared edges counted once


def test_vote_sums_probabilities_per_patch_and_keeps_unseen_patches() -> None:
    patches = np.array([5, 5, 5, 9, 9, 7])
    scores = np.array([[0.6, 0.4], [0.6, 0.4], [0.1, 0.9], [0.2, 0.8], [0.7, 0.3], [0.0, 0.0]])
    fallback = np.array([0, 0, 0, 0, 0, 1])
    # patch 5: 1.3 against 1.7 -> class 1; patch 9: 0.9 against 1.1 -> class 1; patch 7: unseen
    np.testing.assert_array_equal(vote(scores, patches, fallback), [1, 1, 1, 1, 1, 1])
    np.testing.assert_array_equal(vote(scores[:, ::-1], patches, fallback), [0, 0, 0, 0, 0, 1])


def test_mesh_edges_are_the_unique_sorted_vertex_pairs_of_the_faces() -> None:
    rng = np.random.default_rng(4)
    faces = rng.integers(0, 40, size=(120, 3))
    faces[0] = [5, 5, 7]  # a degenerate face: its self-edge is dropped
    pairs = {tuple(sorted((int(f[i]), int(f[(i + 1) % 3])))) for f in faces for i in range(3)}
    want = np.array(sorted(p for p in pairs if p[0] != p[1]))
    np.testing.assert_array_equal(mesh_edges(rng.random((40, 3)), faces), want)
