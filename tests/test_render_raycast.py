"""Ray caster against hand-computed hits."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from jpseg.errors import InputError
from jpseg.render.raycast import RayCaster, pinhole_rays

# A 2 x 2 m quad in the plane z = 2, split along its diagonal (-1,-1)-(1,1).
QUAD_V = np.array([[-1, -1, 2], [1, -1, 2], [1, 1, 2], [-1, 1, 2]], dtype=np.float32)
QUAD_F = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)
# 6 x 4 image: pixel centres at x = (j - 2.5) / 2, y = (i - 1.4) / 2 on the plane z = 2.
K = np.array([[4.0, 0, 2.5], [0, 4.0, 1.4], [0, 0, 1]])
W, H = 6, 4


def expected_quad(x: np.ndarray, y: np.ndarray):
    """Triangle id and barycentric weights of the quad at plane points (x, y), by hand."""
    inside = (np.abs(x) < 1) & (np.abs(y) < 1)
    lower = y < x  # triangle 0 = (v0, v1, v2) holds the points with y < x
    tri = np.where(inside, np.where(lower, 0, 1), -1)
    w_lower = np.stack([(1 - x) / 2, (x - y) / 2, (y + 1) / 2], axis=-1)
    w_upper = np.stack([(1 - y) / 2, (x + 1) / 2, (y - x) / 2], axis=-1)
    bary = np.where(lower[..., None], w_lower, w_upper)
    bary[~inside] = 0
    return tri, bary


def test_quad_head_on_identity_pose():
    caster = RayCaster(QUAD_V, QUAD_F)
    hits = caster.cast(K, np.eye(4), W, H)
    assert hits.triangle.shape == (H, W) and hits.triangle.dtype == np.int64
    assert hits.bary.shape == (H, W, 3) and hits.bary.dtype == np.float32
    assert hits.depth.dtype == np.float32 and hits.normal.dtype == np.float32
    ii, jj = np.mgrid[0:H, 0:W]
    x, y = (jj - 2.5) / 2, (ii - 1.4) / 2
    tri, bary = expected_quad(x, y)
    np.testing.assert_array_equal(hits.triangle, tri)
    np.testing.assert_array_equal(hits.hit, tri >= 0)
    assert hits.hit.sum() == 16  # columns 1..4, all rows
    np.testing.assert_allclose(hits.bary, bary, atol=1e-5)
    np.testing.assert_allclose(hits.bary[hits.hit].sum(-1), 1.0, atol=1e-6)
    np.testing.assert_allclose(hits.depth[hits.hit], 2.0, atol=1e-6)
    assert np.all(np.isinf(hits.depth[~hits.hit]))
    np.testing.assert_allclose(hits.normal[hits.hit], [[0, 0, 1]] * 16, atol=1e-6)
    assert np.all(hits.normal[~hits.hit] == 0) and np.all(hits.bary[~hits.hit] == 0)
    points = caster.hit_points(hits)
    expected = np.stack([x, y, np.full_like(x, 2.0)], axis=-1)
    assert np.abs(points[hits.hit] - expected[hits.hit]).max() < 1e-4
    assert np.all(np.isnan(points[~hits.hit]))


def test_quad_from_a_turned_camera():
    """Camera at z = 4 looking down (-z): camera x = world x, camera y = world -y, depth 2."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = [0.0, 0.0, 4.0]
    caster = RayCaster(QUAD_V, QUAD_F)
    hits = caster.cast(K, pose, W, H)
    ii, jj = np.mgrid[0:H, 0:W]
    x, y = (jj - 2.5) / 2, -(ii - 1.4) / 2
    tri, bary = expected_quad(x, y)
    np.testing.assert_array_equal(hits.triangle, tri)
    np.testing.assert_allclose(hits.bary, bary, atol=1e-5)
    np.testing.assert_allclose(hits.depth[hits.hit], 2.0, atol=1e-6)
    # The quad's normal (+z) now faces the camera.
    np.testing.assert_allclose(hits.normal[hits.hit], [[0, 0, 1]] * hits.hit.sum(), atol=1e-6)
    world = np.stack([x, y, np.full_like(x, 2.0)], axis=-1)
    assert np.abs(caster.hit_points(hits)[hits.hit] - world[hits.hit]).max() < 1e-4


def test_pinhole_rays_project_back_to_their_pixel():
    rng = np.random.default_rng(0)
    angles = rng.uniform(-np.pi, np.pi, 3)
    pose = np.eye(4)
    pose[:3, :3] = trimesh.transformations.euler_matrix(*angles)[:3, :3]
    pose[:3, 3] = [0.3, -1.0, 2.0]
    intrinsic = np.array([[577.87, 0, 319.5], [0, 577.87, 239.5], [0, 0, 1]])
    rays = pinhole_rays(intrinsic, pose, 640, 480)
    assert rays.shape == (480, 640, 6) and rays.dtype == np.float32
    np.testing.assert_allclose(rays[..., :3], np.broadcast_to(pose[:3, 3], (480, 640, 3)), atol=1e-6)
    # A point 3 units along each ray, taken back into the camera and projected, lands on the pixel.
    points = rays[..., :3] + 3.0 * rays[..., 3:]
    cam = (points - pose[:3, 3]) @ pose[:3, :3]
    np.testing.assert_allclose(cam[..., 2], 3.0, atol=1e-4)  # t is the z-depth
    pix = cam @ intrinsic.T
    pix = pix[..., :2] / pix[..., 2:]
    ii, jj = np.mgrid[0:480, 0:640]
    np.testing.assert_allclose(pix[..., 0], jj, atol=2e-3)
    np.testing.assert_allclose(pix[..., 1], ii, atol=2e-3)


def inward_box(size: float = 2.0) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents=(size, size, size))
    box.invert()  # normals point into the box
    return box


def test_box_seen_from_inside_shows_only_front_faces():
    box = inward_box()
    caster = RayCaster(box.vertices, box.faces)
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(2000, 3))
    origins = rng.uniform(-0.5, 0.5, size=(2000, 3))
    hits = caster.cast_rays(np.concatenate([origins, directions], axis=1))
    assert hits.hit.all()
    assert np.all(np.einsum("ij,ij->i", hits.normal, directions) < 0)  # every hit faces the ray
    # With unnormalised directions, depth is the ray parameter: the hit point is origin + t d.
    points = origins + hits.depth[:, None] * directions
    assert np.abs(caster.hit_points(hits) - points).max() < 1e-4
    assert np.allclose(np.abs(points).max(axis=1), 1.0, atol=1e-4)  # on the box surface


def test_missing_face_gives_no_hit():
    box = inward_box()
    top = box.triangles_center[:, 2] > 0.99
    caster = RayCaster(box.vertices, box.faces[~top])
    up = np.array([[0.1, -0.2, 0.0, 0.0, 0.0, 1.0], [0.1, -0.2, 0.0, 0.0, 0.0, -1.0]])
    hits = caster.cast_rays(up)
    assert hits.triangle[0] == -1 and not hits.hit[0] and np.isinf(hits.depth[0])
    assert hits.hit[1] and hits.depth[1] == pytest.approx(1.0, abs=1e-6)


def test_cast_rays_keeps_the_ray_shape():
    caster = RayCaster(QUAD_V, QUAD_F)
    rays = np.zeros((2, 3, 6))
    rays[..., 5] = 1.0
    rays[0, :, 0] = [0.5, 0.2, 5.0]  # the last one misses
    hits = caster.cast_rays(rays)
    assert hits.shape == (2, 3) and hits.bary.shape == (2, 3, 3)
    np.testing.assert_array_equal(hits.hit, [[True, True, False], [True, True, True]])


@pytest.mark.parametrize(
    "vertices,faces",
    [
        (QUAD_V, np.zeros((0, 3), dtype=np.int32)),
        (QUAD_V, np.array([[0, 1, 7]])),
        (QUAD_V[:, :2], QUAD_F),
    ],
)
def test_bad_meshes_are_input_errors(vertices, faces):
    with pytest.raises(InputError):
        RayCaster(vertices, faces)


def test_pinhole_rays_for_a_batch_of_poses_equal_single_ones():
    rng = np.random.default_rng(3)
    poses = np.tile(np.eye(4), (2, 3, 1, 1))
    poses[..., :3, :3] = [
        [trimesh.transformations.euler_matrix(*rng.uniform(-3, 3, 3))[:3, :3] for _ in range(3)]
        for _ in range(2)
    ]
    poses[..., :3, 3] = rng.normal(size=(2, 3, 3))
    batch = pinhole_rays(K, poses, W, H)
    assert batch.shape == (2, 3, H, W, 6)
    for a in range(2):
        for b in range(3):
            np.testing.assert_array_equal(batch[a, b], pinhole_rays(K, poses[a, b], W, H))
