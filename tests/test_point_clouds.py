"""Point clouds: reading the point formats open3d knows, and normals estimated and turned into the room."""

from __future__ import annotations

import numpy as np
import pytest

from jpseg.errors import InputError
from jpseg.geometry import point_normals, surface_normals
from jpseg.io.mesh import Mesh, read_mesh


def room_points(step: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """Points on a 4 × 3 m floor, its four 2.5 m walls and a 1 × 0.8 m table top at 0.75 m, and the
    normal each surface has facing into the room (the table's top: up)."""
    u = np.arange(0, 4 + 1e-9, step)
    v = np.arange(0, 3 + 1e-9, step)
    h = np.arange(step, 2.5 + 1e-9, step)
    parts = [(np.stack(np.meshgrid(u, v, [0.0]), -1).reshape(-1, 3), (0, 0, 1))]
    parts.append((np.stack(np.meshgrid(u, [0.0], h), -1).reshape(-1, 3), (0, 1, 0)))
    parts.append((np.stack(np.meshgrid(u, [3.0], h), -1).reshape(-1, 3), (0, -1, 0)))
    parts.append((np.stack(np.meshgrid([0.0], v, h), -1).reshape(-1, 3), (1, 0, 0)))
    parts.append((np.stack(np.meshgrid([4.0], v, h), -1).reshape(-1, 3), (-1, 0, 0)))
    tu, tv = np.arange(2.6, 3.6 + 1e-9, step), np.arange(1.0, 1.8 + 1e-9, step)
    parts.append((np.stack(np.meshgrid(tu, tv, [0.75]), -1).reshape(-1, 3), (0, 0, 1)))
    points = np.concatenate([p for p, _ in parts])
    facing = np.concatenate([np.tile(n, (len(p), 1)) for p, n in parts]).astype(np.float64)
    return points.astype(np.float32), facing


def test_normals_face_into_the_room() -> None:
    points, facing = room_points()
    normals = point_normals(points)
    assert normals.shape == points.shape and normals.dtype == np.float32
    agree = np.einsum("ij,ij->i", normals, facing)
    # corners and edges fit a bent plane; everywhere else the normal is the surface's, turned inwards
    assert np.mean(agree > 0.95) > 0.9 and np.mean(agree < 0) < 0.02
    np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1, atol=1e-5)
    assert (surface_normals(Mesh(points)) == normals).all()


def test_point_formats_read_through_open3d(tmp_path) -> None:
    points, _ = room_points(0.2)
    path = tmp_path / "room.xyz"
    np.savetxt(path, points, fmt="%.4f")
    cloud = read_mesh(path)
    assert cloud.is_point_cloud and cloud.colors is None
    np.testing.assert_allclose(cloud.vertices, points, atol=1e-4)
    coloured = tmp_path / "room.xyzrgb"
    np.savetxt(
        coloured, np.concatenate([points, np.tile([[1.0, 0.5, 0.0]], (len(points), 1))], 1), fmt="%.4f"
    )
    assert (read_mesh(coloured).colors == [255, 128, 0]).all()
    empty = tmp_path / "empty.pcd"
    header = ["VERSION 0.7", "FIELDS x y z", "SIZE 4 4 4", "TYPE F F F", "COUNT 1 1 1", "WIDTH 0", "HEIGHT 1"]
    empty.write_text("\n".join([*header, "POINTS 0", "DATA ascii", ""]))
    with pytest.raises(InputError, match="no points"):
        read_mesh(empty)
