"""Textured meshes: read from OBJ + MTL + image, GLB and MeshLab's textured PLY, and rendered from the
texture at each hit point's UV rather than from the vertex colours."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner
from PIL import Image

from jpseg.cli.main import cli
from jpseg.io.benchmark import read_labels
from jpseg.io.mesh import Texture, ply_fields, read_mesh, write_ply
from jpseg.render.cameras import look_at
from jpseg.render.images import Shader
from jpseg.render.raycast import RayCaster
from jpseg.synth.scene import model_room

CELL = 8  # texels a side of each face's cell in the atlas
MARGIN = 1.5  # texels between a face's corners and its cell's border: bilinear reads stay in the cell


@pytest.fixture(scope="module")
def room():
    """A small modelled room (coarse grid: large faces, as a decimated scan has), one vertex a
    position (the parts of a modelled room meet at vertices of their own)."""
    model = model_room("office", np.random.default_rng([3, 1]), spacing=0.12, frames=8).model
    vertices, first, index = np.unique(
        model.vertices.astype(np.float32), axis=0, return_index=True, return_inverse=True
    )
    faces = index.ravel()[model.faces]
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    return vertices, faces.astype(np.int32), model.colors[first]


def atlas(faces: np.ndarray) -> tuple[np.ndarray, int, np.ndarray]:
    """Per-face cells of a square atlas: (F, 3, 2) texel positions (x right, y down) of the corners,
    the atlas side in texels, and the (F, 2) top-left texel of each face's cell."""
    side = int(np.ceil(np.sqrt(len(faces))))
    cell = np.stack([np.arange(len(faces)) % side, np.arange(len(faces)) // side], 1) * CELL
    corners = np.array([[MARGIN, MARGIN], [CELL - MARGIN, MARGIN], [MARGIN, CELL - MARGIN]], np.float32)
    return (cell[:, None, :] + corners).astype(np.float32), side * CELL, cell


def to_uv(texels: np.ndarray, size: int) -> np.ndarray:
    """Texel positions (x right, y down, pixel centres at +0.5) to OpenGL UV (v up)."""
    return np.stack([texels[..., 0] / size, 1 - texels[..., 1] / size], -1).astype(np.float32)


def bake(faces: np.ndarray, colors: np.ndarray, detail: int) -> Texture:
    """The vertex colours baked into an atlas finer than the vertices: each texel of a face's cell
    holds the colours interpolated at its barycentrics (clamped to the triangle), plus a checker
    of +-``detail`` in 2-texel squares (the detail no vertex colour can hold)."""
    texels, size, cell = atlas(faces)
    iy, ix = np.mgrid[0:CELL, 0:CELL]
    centre = np.stack([ix, iy], -1).reshape(-1, 2) + 0.5  # (CELL², 2) within the cell
    p0, p1, p2 = (texels[:, k] - cell for k in range(3))  # (F, 2) each, cell-relative
    e1, e2 = p1 - p0, p2 - p0
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    d = centre[None] - p0[:, None]
    w1 = (d[..., 0] * e2[:, None, 1] - d[..., 1] * e2[:, None, 0]) / det[:, None]
    w2 = (e1[:, None, 0] * d[..., 1] - e1[:, None, 1] * d[..., 0]) / det[:, None]
    w = np.clip(np.stack([1 - w1 - w2, w1, w2], -1), 0, None)
    w /= w.sum(-1, keepdims=True)
    rgb = np.einsum("fpk,fkc->fpc", w, colors[faces].astype(np.float64))
    checker = np.where(((ix // 2 + iy // 2) % 2).reshape(-1) == 0, detail, -detail)
    rgb = np.clip(rgb + checker[None, :, None] + 0.5, 0, 255).astype(np.uint8)
    image = np.zeros((size, size, 3), np.uint8)
    rows = (cell[:, None, 1] + iy.reshape(1, -1)).ravel()
    cols = (cell[:, None, 0] + ix.reshape(1, -1)).ravel()
    image[rows, cols] = rgb.reshape(-1, 3)
    return Texture(to_uv(texels, size), image)


def reference_sample(texture: Texture, uv: np.ndarray) -> np.ndarray:
    """Bilinear texture lookup, written out in numpy: the coordinates repeat, the texels' centres
    at +0.5, the four texels clamped to the image."""
    h, w = texture.image.shape[:2]
    x = (uv[:, 0] % 1.0) * w - 0.5
    y = (1 - uv[:, 1] % 1.0) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    img = texture.image.astype(np.float64)

    def at(yy, xx):
        return img[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)]

    top = (1 - fx) * at(y0, x0) + fx * at(y0, x0 + 1)
    bottom = (1 - fx) * at(y0 + 1, x0) + fx * at(y0 + 1, x0 + 1)
    return (1 - fy) * top + fy * bottom


def view(vertices: np.ndarray, faces: np.ndarray):
    """The hits of one 160 x 120 view from inside the room toward its far corner."""
    lo, hi = vertices.min(0), vertices.max(0)
    eye = lo + (hi - lo) * np.array([0.2, 0.25, 0.6])
    target = lo + (hi - lo) * np.array([0.8, 0.75, 0.3])
    k = np.array([[120.0, 0, 80], [0, 120.0, 60], [0, 0, 1]])
    return RayCaster(vertices, faces).cast(k, look_at(eye, target), 160, 120)


def test_a_view_of_a_textured_room_shows_the_texture_not_the_vertex_colours(room):
    v, f, colors = room
    hits = view(v, f)
    hit = hits.hit.ravel()
    assert hit.mean() > 0.6  # (a generated room has holes where its scan saw nothing)
    # 1. one flat colour a face, unlike its vertex colours: every pixel shows the colour of its face
    rng = np.random.default_rng(0)
    face_rgb = rng.integers(0, 256, (len(f), 3), dtype=np.uint8)
    flat = Texture(bake(f, colors, 0).uv, np.zeros((1, 1, 3), np.uint8))
    texels, size, cell = atlas(f)
    image = np.zeros((size, size, 3), np.uint8)
    for k in range(CELL * CELL):
        image[cell[:, 1] + k // CELL, cell[:, 0] + k % CELL] = face_rgb
    flat = Texture(flat.uv, image)
    shown = Shader(f, colors, texture=flat).shade(hits).color.reshape(-1, 3)
    np.testing.assert_array_equal(shown[hit], face_rgb[hits.triangle.ravel()[hit]])
    assert (shown[~hit] == 0).all()
    # 2. the vertex colours baked finer, with detail: the view samples the texture at the hit UV
    textured = bake(f, colors, detail=40)
    tri, w = hits.triangle.ravel()[hit], hits.bary.reshape(-1, 3)[hit]
    uv = np.einsum("pk,pkc->pc", w.astype(np.float64), textured.uv[tri].astype(np.float64))
    got = Shader(f, colors, texture=textured).shade(hits).color.reshape(-1, 3)[hit].astype(int)
    assert np.abs(got - reference_sample(textured, uv)).max() <= 1
    vertex_view = Shader(f, colors).shade(hits).color.reshape(-1, 3)[hit].astype(int)
    assert (
        np.abs(got - vertex_view).mean() > 12
    )  # the +-40 checker is seen (blurred, clipped), not the vertex colours
    # 3. baked without detail, the texture holds the vertex colours: both views agree
    plain = Shader(f, colors, texture=bake(f, colors, detail=0)).shade(hits).color.reshape(-1, 3)[hit]
    assert np.abs(plain.astype(int) - vertex_view).mean() < 3


def textured_trimesh(vertices, faces, texture: Texture) -> trimesh.Trimesh:
    """The mesh with its texture as trimesh exports it: a vertex per face corner (the UVs differ);
    a white base colour (trimesh's default material would write glTF's baseColorFactor 0.4)."""
    corners = faces.reshape(-1)
    material = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(texture.image), baseColorFactor=[1.0, 1.0, 1.0, 1.0]
    )
    visual = trimesh.visual.TextureVisuals(uv=texture.uv.reshape(-1, 2), material=material)
    return trimesh.Trimesh(
        vertices[corners], np.arange(len(corners)).reshape(-1, 3), visual=visual, process=False
    )


@pytest.mark.parametrize("suffix", [".obj", ".glb", ".ply"])
def test_textured_files_read_back_with_their_texture_and_one_vertex_per_position(tmp_path, room, suffix):
    """OBJ + MTL + PNG and GLB (through trimesh), and the PLY of MeshLab's layout (jpseg's own writer):
    the texture comes back per face corner, the vertices welded again where the format split them."""
    v, f, colors = room
    texture = bake(f, colors, detail=40)
    path = tmp_path / f"room{suffix}"
    if suffix == ".ply":
        write_ply(path, ply_fields(v, colors), f, texture=texture)
    else:
        textured_trimesh(v, f, texture).export(path)
    mesh = read_mesh(path)
    assert mesh.texture is not None and mesh.num_vertices == len(np.unique(v, axis=0))
    np.testing.assert_array_equal(mesh.texture.image, texture.image)
    np.testing.assert_allclose(mesh.texture.uv, texture.uv, atol=1e-6)
    # the same triangles, corner by corner (an OBJ's text keeps about 8 digits)
    np.testing.assert_allclose(mesh.vertices[mesh.faces], v[f], atol=1e-6)
    if suffix == ".ply":  # the numpy reader of this layout against plyfile's
        from jpseg.io.mesh import _read_ply_generic

        slow = _read_ply_generic(path)
        np.testing.assert_array_equal(slow.texture.uv, mesh.texture.uv)
        np.testing.assert_array_equal(slow.faces, mesh.faces)
    files = {p.name for p in mesh.sidecars}
    assert (
        files
        == {".obj": {"material.mtl", "material_0.png"}, ".glb": set(), ".ply": {"room_texture.png"}}[suffix]
    )


def checker_strength(folder) -> float:
    """The mean step between horizontally neighbouring hit pixels over a view set's colour images."""
    import cv2

    steps = []
    for jpg in sorted(folder.glob("*.jpg")):
        rgb = cv2.imread(str(jpg))[:, :, ::-1].astype(int)
        hit = rgb.sum(-1) > 0
        steps.append(np.abs(np.diff(rgb, axis=1)).sum(-1)[hit[:, 1:] & hit[:, :-1]].mean())
    assert steps
    return float(np.mean(steps))


@pytest.mark.parametrize("suffix", [".obj", ".glb"])
def test_predict_renders_a_textured_mesh_from_its_texture(tmp_path, room, suffix):
    """`jpseg predict` on a textured OBJ (z up, found by its floor) and a textured GLB (y up, converted
    to a textured PLY): labels for every vertex, and views that show the texture's checker, which
    the views of the same room from its vertex colours do not have; for the OBJ, a changed texture
    image renders the views again."""
    v, f, colors = room
    texture = bake(f, colors, detail=40)
    vertices = v if suffix == ".obj" else np.stack([v[:, 0], v[:, 2], -v[:, 1]], 1)
    textured_trimesh(vertices, f, texture).export(tmp_path / f"room{suffix}")
    write_ply(tmp_path / "plain.ply", ply_fields(v, colors), f)
    args = ["--out", tmp_path / "out", "--stride", "1.0", "--json"]
    res = CliRunner().invoke(cli, [str(a) for a in ["predict", tmp_path / f"room{suffix}", *args]])
    assert res.exit_code == 0, res.output
    n = json.loads(res.stdout)["scenes"][0]["num_vertices"]
    assert n == len(np.unique(v, axis=0))
    assert len(read_labels(tmp_path / "out" / "predictions" / "room.txt", n)) == n
    res = CliRunner().invoke(
        cli, [str(a) for a in ["render", tmp_path / "plain.ply", "--out", tmp_path / "out"]]
    )
    assert res.exit_code == 0, res.output
    textured = checker_strength(tmp_path / "out" / "room" / "views" / "synthetic" / "color")
    plain = checker_strength(tmp_path / "out" / "plain" / "views" / "synthetic" / "color")
    assert textured > 3 * plain
    if suffix == ".obj":
        first = sorted((tmp_path / "out" / "room" / "views" / "synthetic" / "color").glob("*.jpg"))[0]
        before = first.read_bytes()
        Image.fromarray(255 - texture.image).save(tmp_path / "material_0.png")
        rerun = ["predict", tmp_path / "room.obj", *args[:-1], "--continue"]
        res = CliRunner().invoke(cli, [str(a) for a in rerun])
        assert res.exit_code == 0, res.output
        assert "material_0.png before it changed: rendering again" in res.stderr, res.stderr
        assert (
            f"room: views coloured from its {texture.image.shape[1]}x{texture.image.shape[0]} texture"
            in res.stderr
        )
        assert first.read_bytes() != before


def test_a_textured_ply_quad_is_fanned_with_its_texture_coordinates(tmp_path, capsys):
    """MeshLab's textured PLY, ASCII, one quad: two triangles (0 1 2), (0 2 3), their corners' (u, v)
    taken from the quad's list in the same order; several texture files are refused, a missing
    image is a warning and leaves the mesh untextured."""
    import cv2

    from jpseg.errors import InputError

    cv2.imwrite(str(tmp_path / "t.png"), np.zeros((2, 2, 3), np.uint8))

    def write(comments: str) -> None:
        (tmp_path / "q.ply").write_text(
            "ply\nformat ascii 1.0\n" + comments + "element vertex 4\nproperty float x\nproperty float y\n"
            "property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            "property list uchar float texcoord\nend_header\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n"
            "4 0 1 2 3 8 0 0 0.5 0 0.5 0.25 0 0.25\n"
        )

    write("comment TextureFile t.png\n")
    mesh = read_mesh(tmp_path / "q.ply")
    assert mesh.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert mesh.texture.uv.tolist() == [[[0, 0], [0.5, 0], [0.5, 0.25]], [[0, 0], [0.5, 0.25], [0, 0.25]]]
    assert mesh.texture.image.shape == (2, 2, 3) and [p.name for p in mesh.sidecars] == ["t.png"]
    write("comment TextureFile t.png\ncomment TextureFile u.png\n")
    with pytest.raises(InputError, match="2 texture files"):
        read_mesh(tmp_path / "q.ply")
    write("comment TextureFile gone.png\n")
    assert read_mesh(tmp_path / "q.ply").texture is None
    assert "texture image gone.png is missing or unreadable" in capsys.readouterr().err


def test_an_obj_texture_is_found_as_trimesh_finds_it_and_welded_without_its_image(tmp_path, room, capsys):
    """``map_kd`` in lower case and an image name with a space (trimesh takes the rest of the line):
    the image is one of the texture's files (the stamps see it change); with the image gone, the
    mesh keeps the same welded vertices, only untextured."""
    v, f, colors = room
    textured_trimesh(v, f, bake(f, colors, detail=40)).export(tmp_path / "room.obj")
    (tmp_path / "material_0.png").rename(tmp_path / "my tex.png")
    mtl = tmp_path / "material.mtl"
    mtl.write_text(mtl.read_text().replace("map_Kd material_0.png", "map_kd my tex.png"))
    mesh = read_mesh(tmp_path / "room.obj")
    assert mesh.texture is not None and {p.name for p in mesh.sidecars} == {"material.mtl", "my tex.png"}
    (tmp_path / "my tex.png").unlink()
    bare = read_mesh(tmp_path / "room.obj")
    assert bare.texture is None and bare.num_vertices == mesh.num_vertices == len(np.unique(v, axis=0))
    np.testing.assert_array_equal(bare.faces, mesh.faces)


def test_a_gltf_base_colour_factor_scales_the_texture_in_linear_light(tmp_path):
    """glTF's baseColorFactor multiplies the texels decoded to linear light: sRGB 200 (linear 0.578)
    by 0.5 is linear 0.289, sRGB 147; a factor of 1 leaves the texels as they are."""
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    uv = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    material = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(np.full((4, 4, 3), 200, np.uint8)),
        baseColorFactor=[0.5, 1.0, 1.0, 1.0],
    )
    visual = trimesh.visual.TextureVisuals(uv=uv, material=material)
    trimesh.Trimesh(square, [[0, 1, 2], [0, 2, 3]], visual=visual, process=False).export(tmp_path / "m.glb")
    assert read_mesh(tmp_path / "m.glb").texture.image[0, 0].tolist() == [147, 200, 200]


def test_a_gltf_is_read_with_its_external_buffers_as_sidecars(tmp_path):
    """A .gltf keeps its geometry and images in external buffers: they are the mesh's sidecars (so
    the stamps see them change), the JSON's data: URIs are not."""
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    material = trimesh.visual.material.PBRMaterial(
        baseColorTexture=Image.fromarray(np.full((4, 4, 3), 90, np.uint8)),
        baseColorFactor=[1.0, 1.0, 1.0, 1.0],
    )
    visual = trimesh.visual.TextureVisuals(uv=square[:, :2], material=material)
    mesh = trimesh.Trimesh(square, [[0, 1, 2], [0, 2, 3]], visual=visual, process=False)
    files = trimesh.exchange.gltf.export_gltf(mesh)
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    read = read_mesh(tmp_path / "model.gltf")
    buffers = {name for name in files if name != "model.gltf"}
    assert {p.name for p in read.sidecars} == buffers and len(buffers) > 1
    assert read.texture.image[0, 0].tolist() == [90, 90, 90]
