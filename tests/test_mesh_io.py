"""Mesh reading (binary/ASCII PLY, trimesh formats, point clouds), labelled PLY writing, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import grid_mesh, ply_records, write_bad_meshes, write_with_plyfile
from plyfile import PlyData, PlyElement

from jpseg.classes import palette_colors
from jpseg.errors import InputError
from jpseg.io.mesh import ply_fields, read_mesh, write_labelled_ply, write_ply


def test_labelled_ply_round_trip_through_plyfile_trimesh_open3d(tmp_path):
    import open3d as o3d
    import trimesh

    v, f, _ = grid_mesh(7, 6)
    labels = np.arange(len(v)) % 41
    labels[3] = 39
    path = tmp_path / "l.ply"
    write_labelled_ply(path, v, f, labels)
    ply = PlyData.read(str(path))
    assert np.array_equal(np.stack([ply["vertex"][c] for c in "xyz"], 1), v)
    assert np.array_equal(ply["vertex"]["label"], labels)
    assert np.array_equal(np.stack(ply["face"]["vertex_indices"]), f)
    rgb = np.stack([ply["vertex"][c] for c in ("red", "green", "blue")], 1)
    assert np.array_equal(rgb, palette_colors(labels))
    tm = trimesh.load(str(path), process=False)
    assert np.array_equal(np.asarray(tm.vertices, np.float32), v) and np.array_equal(tm.faces, f)
    assert np.array_equal(tm.visual.vertex_colors[:, :3], palette_colors(labels))
    om = o3d.io.read_triangle_mesh(str(path))
    assert np.array_equal(np.asarray(om.triangles), f)
    assert np.allclose(np.asarray(om.vertex_colors) * 255, palette_colors(labels), atol=0.5)
    pc = o3d.t.io.read_point_cloud(str(path))
    assert np.array_equal(pc.point["label"].numpy().ravel(), labels)
    back = read_mesh(path)
    assert (
        np.array_equal(back.vertices, v)
        and np.array_equal(back.faces, f)
        and np.array_equal(back.labels, labels)
    )


def test_ascii_and_binary_give_the_same_scene(tmp_path):
    v, f, c = grid_mesh(5, 4)
    write_with_plyfile(tmp_path / "a.ply", v, f, c, text=True)
    write_with_plyfile(tmp_path / "b.ply", v, f, c, text=False)
    a, b = read_mesh(tmp_path / "a.ply"), read_mesh(tmp_path / "b.ply")
    for x, y in ((a.vertices, b.vertices), (a.faces, b.faces), (a.colors, b.colors)):
        assert np.array_equal(x, y)
    assert np.array_equal(b.vertices, v) and np.array_equal(b.colors, c)


def test_quads_are_triangulated_and_point_clouds_load(tmp_path):
    v, _, c = grid_mesh(2, 2)
    face = np.empty(1, dtype=[("vertex_indices", "O")])
    face["vertex_indices"][0] = np.array([0, 1, 3, 2], np.int32)
    PlyData([PlyElement.describe(ply_records(v, c), "vertex"), PlyElement.describe(face, "face")]).write(
        str(tmp_path / "q.ply")
    )
    assert read_mesh(tmp_path / "q.ply").faces.tolist() == [[0, 1, 3], [0, 3, 2]]
    write_ply(tmp_path / "p.ply", ply_fields(v))
    cloud = read_mesh(tmp_path / "p.ply")
    assert cloud.is_point_cloud and cloud.num_vertices == 4 and cloud.colors is None


def test_obj_through_trimesh(tmp_path):
    (tmp_path / "m.obj").write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n")
    m = read_mesh(tmp_path / "m.obj")
    assert m.faces.tolist() == [[0, 1, 2]] and m.colors[0].tolist() == [255, 0, 0]


def test_bad_inputs_raise_one_line_errors_naming_the_file(tmp_path):
    for name, message in write_bad_meshes(tmp_path).items():
        with pytest.raises(InputError, match=message) as err:
            read_mesh(tmp_path / name)
        assert name in str(err.value) and "\n" not in str(err.value)
