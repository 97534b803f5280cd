"""Mesh reading (binary/ASCII PLY, trimesh formats, point clouds), labelled PLY writing, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import grid_mesh
from plyfile import PlyData, PlyElement

from jpseg.classes import palette_colors
from jpseg.errors import InputError
from jpseg.io.mesh import read_mesh, write_labelled_ply, write_ply


def ply_records(vertices, colors, labels=None):
    dt = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if labels is not None:
        dt.append(("label", "u2"))
    rec = np.empty(len(vertices), dtype=dt)
    rec["x"], rec["y"], rec["z"] = vertices.T
    rec["red"], rec["green"], rec["blue"] = colors.T
    if labels is not None:
        rec["label"] = labels
    return rec


def write_with_plyfile(path, vertices, faces, colors, text):
    face = np.empty(len(faces), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = faces
    PlyData(
        [PlyElement.describe(ply_records(vertices, colors), "vertex"), PlyElement.describe(face, "face")],
        text=text,
    ).write(str(path))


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
    write_ply(tmp_path / "p.ply", {"x": v[:, 0], "y": v[:, 1], "z": v[:, 2]})
    cloud = read_mesh(tmp_path / "p.ply")
    assert cloud.is_point_cloud and cloud.num_vertices == 4 and cloud.colors is None


def test_obj_through_trimesh(tmp_path):
    (tmp_path / "m.obj").write_text("v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 1\nf 1 2 3\n")
    m = read_mesh(tmp_path / "m.obj")
    assert m.faces.tolist() == [[0, 1, 2]] and m.colors[0].tolist() == [255, 0, 0]


def bad_inputs(tmp_path):
    v, f, c = grid_mesh(4, 4)
    good = tmp_path / "good.ply"
    write_with_plyfile(good, v, f, c, text=False)
    data = good.read_bytes()
    (tmp_path / "empty.ply").write_bytes(b"")
    (tmp_path / "truncated.ply").write_bytes(data[: len(data) - 20])
    (tmp_path / "novertex.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n"
    )
    (tmp_path / "zero.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
        b"end_header\n"
    )
    nan_v = v.copy()
    nan_v[2, 1] = np.nan
    write_with_plyfile(tmp_path / "nan.ply", nan_v, f, c, text=False)
    bad_f = f.copy()
    bad_f[0, 0] = 99
    write_with_plyfile(tmp_path / "range.ply", v, bad_f, c, text=False)
    (tmp_path / "garbage.ply").write_bytes(b"not a ply at all\n")
    write_with_plyfile(
        tmp_path / "point.ply", np.full_like(v, 0.5), f, c, text=False
    )  # every vertex at one spot
    (tmp_path / "relative.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"
    )  # trimesh misreads these
    return {
        "empty.ply": "empty",
        "truncated.ply": "truncated",
        "novertex.ply": "no vertex element",
        "zero.ply": "no vertices",
        "nan.ply": "1 of 16 vertices have NaN",
        "range.ply": "out of range",
        "garbage.ply": "not a PLY",
        "missing.ply": "no such file",
        "point.ply": "all 16 vertices are at one point",
        "relative.obj": "faces use relative",
    }


def test_bad_inputs_raise_one_line_errors_naming_the_file(tmp_path):
    for name, message in bad_inputs(tmp_path).items():
        with pytest.raises(InputError, match=message) as err:
            read_mesh(tmp_path / name)
        assert name in str(err.value) and "\n" not in str(err.value)
