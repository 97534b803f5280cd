"""Read any mesh into one structure; write PLY files (labelled meshes, ScanNet-style meshes).

PLY goes through a numpy fast path for the binary triangle layout ScanNet uses and through
plyfile for everything else (ASCII, big-endian, polygons, MeshLab's textured PLY); OBJ/OFF/STL/GLB
go through trimesh. A textured mesh keeps its texture (:class:`Texture`) beside the colours sampled
at its vertices.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from jpseg.classes import palette_colors
from jpseg.errors import InputError
from jpseg.io.atomic import atomic_path, write_bytes

_PLY_TYPES = {
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
}
_NUMPY_TO_PLY = {
    "i1": "char",
    "u1": "uchar",
    "i2": "short",
    "u2": "ushort",
    "i4": "int",
    "u4": "uint",
    "f4": "float",
    "f8": "double",
}
MESH_SUFFIXES = (".ply", ".obj", ".off", ".stl", ".glb", ".gltf")
#: Point-cloud formats that open3d reads (a PLY without faces is a point cloud too).
POINT_SUFFIXES = (".pcd", ".xyz", ".xyzn", ".xyzrgb", ".pts")


@dataclass
class Texture:
    """A mesh's colour texture: ``uv`` (F, 3, 2) float32, the texture coordinates of each face's
    corners (OpenGL's convention: u to the right, v up, so v = 1 is the image's first row; wrapping
    past 0..1); ``image`` (H, W, 3) uint8 RGB."""

    uv: np.ndarray
    image: np.ndarray


@dataclass
class Mesh:
    """A triangle mesh or a point cloud (``faces`` with zero rows).

    vertices: (N, 3) float32 metres; faces: (F, 3) int32; colors: (N, 3) uint8 or None;
    labels: (N,) int32 nyu40 ids or None (from a ``label`` vertex property); confidence: (N,)
    float32 in [0, 1] or None (from a ``confidence`` property, as jpseg's labelled PLY has);
    texture: the colour texture of a textured mesh, or None; sidecars: the files beside the mesh
    file that it was read from (an OBJ's MTL and the images it names, a glTF's external buffers and
    images, a textured PLY's image; missing ones too), which stamps record.
    """

    vertices: np.ndarray
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    colors: np.ndarray | None = None
    labels: np.ndarray | None = None
    path: Path | None = None
    confidence: np.ndarray | None = None
    texture: Texture | None = None
    sidecars: tuple[Path, ...] = ()

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    @property
    def is_point_cloud(self) -> bool:
        return self.faces.shape[0] == 0


def read_mesh(path: str | Path) -> Mesh:
    """Read a mesh or point cloud file, validating it. Raises InputError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such file" if not path.exists() else "not a file", path)
    if path.stat().st_size == 0:
        raise InputError("file is empty", path)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        mesh = _read_ply(path)
    elif suffix in MESH_SUFFIXES:
        mesh = _read_trimesh(path)
    elif suffix in POINT_SUFFIXES:
        mesh = _read_points(path)
    else:
        known = ", ".join(MESH_SUFFIXES + POINT_SUFFIXES)
        raise InputError(f"unsupported mesh format {suffix!r} (use one of {known})", path)
    mesh.path = path
    _validate(mesh, path)
    return mesh


def _validate(mesh: Mesh, path: Path) -> None:
    n = mesh.num_vertices
    if n == 0:
        raise InputError("mesh has no vertices", path)
    if not np.isfinite(mesh.vertices).all():
        bad = int((~np.isfinite(mesh.vertices)).any(axis=1).sum())
        raise InputError(f"{bad} of {n} vertices have NaN or infinite coordinates", path)
    if mesh.faces.size:
        lo, hi = int(mesh.faces.min()), int(mesh.faces.max())
        if lo < 0 or hi >= n:
            raise InputError(f"face vertex index {hi if hi >= n else lo} out of range for {n} vertices", path)
        if (mesh.vertices.min(0) == mesh.vertices.max(0)).all():
            raise InputError(f"all {n} vertices are at one point: a mesh without extent", path)
    if mesh.texture is not None and not np.isfinite(mesh.texture.uv).all():
        raise InputError("texture coordinates are NaN or infinite", path)


# ---------------------------------------------------------------------------------------------- PLY


def _parse_header(head: bytes, path: Path) -> tuple[str, list[tuple[str, int, list[tuple]]], int]:
    """Return (format, elements, header byte length); elements are (name, count, properties), a
    property being ("scalar", name, dtype) or ("list", name, count dtype, item dtype)."""
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        raise InputError("not a PLY file (no 'ply' magic or no end_header)", path)
    nl = head.find(b"\n", end)
    if nl < 0:
        raise InputError("truncated PLY header", path)
    fmt = ""
    elements: list[tuple[str, int, list[tuple]]] = []
    for raw in head[:end].decode("ascii", "replace").splitlines()[1:]:
        words = raw.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        try:
            if words[0] == "format":
                fmt = words[1]
            elif words[0] == "element":
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and words[1] == "list":
                elements[-1][2].append(("list", words[4], _PLY_TYPES[words[2]], _PLY_TYPES[words[3]]))
            elif words[0] == "property":
                elements[-1][2].append(("scalar", words[2], _PLY_TYPES[words[1]]))
        except (IndexError, KeyError, ValueError):
            raise InputError(f"malformed PLY header line {raw.strip()!r}", path) from None
    return fmt, elements, nl + 1


def vertex_count(path: str | Path) -> int:
    """A mesh file's vertex count: from the header alone for a PLY, else by reading it."""
    path = Path(path)
    if path.suffix.lower() == ".ply":
        with open(path, "rb") as fh:
            _, elements, _ = _parse_header(fh.read(1 << 16), path)
        counts = [count for name, count, _ in elements if name == "vertex"]
        if counts:
            return counts[0]
    return read_mesh(path).num_vertices


def _read_ply(path: Path) -> Mesh:
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    fmt, elements, offset = _parse_header(head, path)
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise InputError("PLY has no vertex element", path)
    fast = fmt == "binary_little_endian" and all(
        p[0] == "scalar" for e in elements if e[0] != "face" for p in e[2]
    )
    face_props = next((e[2] for e in elements if e[0] == "face"), [])
    kinds = [(p[0], p[1] == "texcoord") for p in face_props]  # the indices' list, then texcoords'
    if fast and face_props and kinds not in ([("list", False)], [("list", False), ("list", True)]):
        fast = False
    if fast:
        read = _read_ply_binary(path, elements, offset)
        if read is not None:
            mesh, uv = read
            if uv is not None:
                mesh.texture, mesh.sidecars = _ply_texture(_header_comments(head[:offset]), uv, path)
            return mesh
    return _read_ply_generic(path)


def _header_comments(head: bytes) -> list[str]:
    """The ``comment`` lines of a PLY header, without the keyword."""
    lines = head.decode("ascii", "replace").splitlines()
    return [line[len("comment") :].strip() for line in lines if line.split()[:1] == ["comment"]]


def _read_ply_binary(path: Path, elements: list, offset: int) -> tuple[Mesh, np.ndarray | None] | None:
    """Numpy reader for binary little-endian PLY with triangle faces, and their (F, 3, 2) texcoords
    where the faces have them (else None); None if faces are not all triangles (the generic reader
    handles polygons)."""
    data = np.memmap(path, dtype=np.uint8, mode="r")
    vertex = faces = None
    pos = offset
    uv = None
    for name, count, props in elements:
        if name == "face":
            _, _, cnt_t, idx_t = props[0]
            layout = [("n", "<" + cnt_t), ("v", "<" + idx_t, (3,))]
            if len(props) == 2:  # texcoord: six numbers a triangle
                layout += [("m", "<" + props[1][2]), ("t", "<" + props[1][3], (6,))]
            dt = np.dtype(layout)
        else:
            dt = np.dtype([(p[1], "<" + p[2]) for p in props])
        size = count * dt.itemsize
        if pos + size > data.size:
            raise InputError(
                f"truncated PLY: element '{name}' needs {size} bytes, {max(data.size - pos, 0)} left", path
            )
        arr = np.frombuffer(data, dtype=dt, count=count, offset=pos)
        if name == "face":
            if count and not (arr["n"] == 3).all():
                return None
            if count and len(props) == 2 and not (arr["m"] == 6).all():
                return None
            faces = arr["v"].astype(np.int32)
            if len(props) == 2:
                uv = arr["t"].reshape(-1, 3, 2).astype(np.float32)
        elif name == "vertex":
            vertex = arr
        pos += size
    return _mesh_from_vertex_records(vertex, faces, path), uv


def _read_ply_generic(path: Path) -> Mesh:
    from plyfile import PlyData

    texture, sidecars = None, ()
    try:
        ply = PlyData.read(str(path))
        vertex = ply["vertex"].data
        faces = None
        if "face" in ply:
            face_el = ply["face"]
            props = [p.name for p in face_el.properties]
            prop = next((p for p in props if p in ("vertex_indices", "vertex_index")), None)
            if prop is None:
                raise InputError("PLY face element has no vertex_indices property", path)
            faces = _triangulate(face_el.data[prop])
            if "texcoord" in props:
                polys, texcoords = face_el.data[prop], face_el.data["texcoord"]
                if any(len(t) != 2 * len(p) for p, t in zip(polys, texcoords, strict=True)):
                    raise InputError("face texcoord lists do not hold two numbers for each corner", path)
                texture, sidecars = _ply_texture(ply.comments, _triangulate(texcoords, 2), path)
    except InputError:
        raise
    except Exception as exc:  # plyfile raises many kinds on corrupt or truncated files
        raise InputError(f"cannot read PLY ({type(exc).__name__}: {exc})".replace("\n", " "), path) from None
    mesh = _mesh_from_vertex_records(vertex, faces, path)
    mesh.texture, mesh.sidecars = texture, sidecars
    return mesh


def _triangulate(polys: np.ndarray, item: int = 1) -> np.ndarray:
    """Fan-triangulate a sequence of polygons (PLY list property) into (F, 3) int32; with ``item``
    > 1, lists of ``item`` numbers a corner (a ``texcoord`` list: 2) into (F, 3, item) float32."""
    shape, dtype = ((3,), np.int32) if item == 1 else ((3, item), np.float32)
    if len(polys) == 0:
        return np.zeros((0, *shape), dtype)
    if polys.dtype != object and polys.ndim == 2 and polys.shape[1] == 3 * item:
        return polys.reshape(-1, *shape).astype(dtype)
    tris = []
    for p in polys:
        p = np.asarray(p).reshape(-1, *shape[1:])
        if len(p) >= 3:
            tris.append(np.stack([np.broadcast_to(p[0], p[1:-1].shape), p[1:-1], p[2:]], 1))
    return np.concatenate(tris).astype(dtype) if tris else np.zeros((0, *shape), dtype)


def _ply_texture(comments: list[str], uv: np.ndarray, path: Path) -> tuple[Texture | None, tuple[Path, ...]]:
    """The texture of a PLY in MeshLab's layout (the image a ``comment TextureFile NAME`` names,
    beside the PLY, and the corners' (u, v) from the face list ``texcoord``, (F, 3, 2)), or None
    where it names none or the image is unreadable; and the image's path, for the stamps."""
    names = [c[len("TextureFile") :].strip() for c in comments if c.split()[:1] == ["TextureFile"]]
    names = [name for name in names if name]
    if not names:
        return None, ()
    if len(names) > 1:
        raise InputError(f"{len(names)} texture files; jpseg reads PLY with one texture image only", path)
    image = _read_image(path.parent / names[0], path)
    return (None if image is None else Texture(uv, image)), (path.parent / names[0],)


def _read_image(image_path: Path, mesh_path: Path) -> np.ndarray | None:
    """A texture image as (H, W, 3) uint8 RGB, or None, with a warning, where it is missing or unreadable."""
    import cv2

    image = cv2.imread(str(image_path), cv2.IMREAD_COLOR) if image_path.is_file() else None
    if image is None:
        print(
            f"warning: {mesh_path}: texture image {image_path.name} is missing or unreadable: the mesh "
            "is rendered from its vertex colours",
            file=sys.stderr,
        )
        return None
    return np.ascontiguousarray(image[:, :, ::-1])


def _mesh_from_vertex_records(vertex: np.ndarray, faces: np.ndarray | None, path: Path) -> Mesh:
    fields = vertex.dtype.names or ()
    if not all(c in fields for c in "xyz"):
        raise InputError("PLY vertex element lacks x, y, z", path)
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], axis=1).astype(np.float32)
    colors = None
    for r, g, b in (
        ("red", "green", "blue"),
        ("diffuse_red", "diffuse_green", "diffuse_blue"),
        ("r", "g", "b"),
    ):
        if all(c in fields for c in (r, g, b)):
            rgb = np.stack([vertex[r], vertex[g], vertex[b]], axis=1)
            if rgb.dtype.kind == "f":
                rgb = np.clip(rgb * (255.0 if rgb.max(initial=0) <= 1.0 else 1.0) + 0.5, 0, 255)
            colors = rgb.astype(np.uint8)
            break
    labels = np.asarray(vertex["label"]).astype(np.int32) if "label" in fields else None
    confidence = np.asarray(vertex["confidence"]).astype(np.float32) if "confidence" in fields else None
    if faces is None:
        faces = np.zeros((0, 3), np.int32)
    return Mesh(xyz, np.ascontiguousarray(faces, np.int32), colors, labels, confidence=confidence)


# ------------------------------------------------------------------------------------------ trimesh


#: An OBJ face line with a relative (negative) vertex index, which trimesh's reader misreads.
_OBJ_RELATIVE_FACE = re.compile(rb"(?m)^f[ \t][^\n]*?(?:^|[ \t])-[0-9]")


def _read_trimesh(path: Path) -> Mesh:
    import trimesh

    if path.suffix.lower() == ".obj" and _OBJ_RELATIVE_FACE.search(path.read_bytes()):
        raise InputError(
            "faces use relative (negative) vertex indices, which jpseg's OBJ reader does not "
            "take: convert the mesh to PLY (e.g. in MeshLab) first",
            path,
        )
    try:
        geom = trimesh.load(str(path), process=False, force="mesh")
    except Exception as exc:
        raise InputError(f"cannot read mesh ({type(exc).__name__}: {exc})".replace("\n", " "), path) from None
    vertices = np.asarray(getattr(geom, "vertices", np.zeros((0, 3))), dtype=np.float32)
    faces = np.asarray(getattr(geom, "faces", np.zeros((0, 3))), dtype=np.int32).reshape(-1, 3)
    colors = texture = None
    seams = False  # texture coordinates: the reader split the vertices along the seams
    visual = getattr(geom, "visual", None)
    if visual is not None and len(vertices):
        try:
            if visual.kind == "texture":
                seams = getattr(visual, "uv", None) is not None
                texture = _trimesh_texture(visual, faces, path)
                visual = visual.to_color()
            if visual.kind in ("vertex", "face"):
                colors = np.asarray(visual.vertex_colors, dtype=np.uint8)[:, :3]
        except Exception:  # a broken texture leaves the mesh colour-free; the geometry is still usable
            print(f"warning: {path}: could not read colours; the mesh is read without them", file=sys.stderr)
            colors = None
    if seams:  # one vertex again where the seams split it (with or without its image: same vertices)
        keep, faces = _weld(vertices, faces)
        vertices, colors = vertices[keep], None if colors is None else colors[keep]
    return Mesh(vertices, faces, colors, texture=texture, sidecars=_sidecar_files(path))


def _trimesh_texture(visual: object, faces: np.ndarray, path: Path) -> Texture | None:
    """The base-colour texture of a trimesh ``TextureVisuals`` (an OBJ's ``map_Kd``, a glTF's
    ``baseColorTexture``), or None where it has no UVs or no image."""
    uv = getattr(visual, "uv", None)
    material = getattr(visual, "material", None)
    image = getattr(material, "image", None)  # OBJ (SimpleMaterial)
    if image is None:
        image = getattr(material, "baseColorTexture", None)  # glTF (PBRMaterial)
    if uv is None or image is None or len(faces) == 0 or len(uv) <= int(faces.max()):
        return None
    rgb = np.ascontiguousarray(np.asarray(image.convert("RGB"), dtype=np.uint8))
    factor = getattr(material, "baseColorFactor", None)  # glTF: linear multipliers of the texels
    if factor is not None and (np.asarray(factor)[:3] != 255).any():
        rgb = _scale_srgb(rgb, np.asarray(factor, np.float64)[:3] / 255.0)
    corners = np.ascontiguousarray(np.asarray(uv, dtype=np.float32)[:, :2][faces])
    return Texture(corners, rgb)


def _scale_srgb(rgb: np.ndarray, factor: np.ndarray) -> np.ndarray:
    """sRGB colours multiplied by linear ``factor`` per channel, as glTF's base colour is
    (the texels decoded to linear light, scaled, encoded again)."""
    c = rgb / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4) * factor
    out = np.where(linear <= 0.0031308, linear * 12.92, 1.055 * np.power(linear, 1 / 2.4) - 0.055)
    return np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8)


def _weld(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The vertices to keep (one of each position, in the order they first appear) and the faces
    on them: merges the copies a reader makes of a vertex along a texture's seams."""
    rows = np.ascontiguousarray(vertices).view(np.dtype((np.void, vertices.dtype.itemsize * 3))).ravel()
    _, first, inverse = np.unique(rows, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return first[order], rank[inverse.ravel()][faces].astype(np.int32)


def _sidecar_files(path: Path) -> tuple[Path, ...]:
    """The files beside a mesh that trimesh reads it from, found as trimesh finds them: an OBJ's
    MTL (its first ``mtllib``, the rest of that line) and the images it names (``map_Kd`` in any
    case, the rest of the line), both relative to the OBJ; a glTF's external buffers and images
    (a GLB's are usually inside it)."""
    found: list[Path] = []
    suffix = path.suffix.lower()
    if suffix == ".obj":
        with open(path, "rb") as fh:  # (line by line: an OBJ names its MTL near the top)
            name = next((raw[raw.find(b"mtllib") + 6 :] for raw in fh if b"mtllib" in raw), None)
        if name is not None:
            mtl = path.parent / name.decode(errors="replace").strip()
            if mtl.is_file():
                found.append(mtl)
                for line in mtl.read_bytes().decode(errors="replace").splitlines():
                    words = line.strip().split()
                    if len(words) > 1 and words[0].lower() == "map_kd":
                        found.append(path.parent / line[line.lower().index("map_kd") + 6 :].strip())
    elif suffix in (".gltf", ".glb"):
        found += [path.parent / unquote(uri) for uri in _gltf_uris(path)]
    return tuple(dict.fromkeys(found))


def _gltf_uris(path: Path) -> list[str]:
    """The ``buffers[].uri`` and ``images[].uri`` of a glTF (JSON) or GLB (its JSON chunk) that
    name files, not data."""
    import json
    import struct

    try:
        with open(path, "rb") as fh:  # a GLB: its 12-byte header, then the JSON chunk (read alone)
            data = fh.read(20)
            if data[:4] == b"glTF":
                length, kind = struct.unpack_from("<I4s", data, 12)
                data = fh.read(length) if kind == b"JSON" else b"{}"
            else:
                data += fh.read()
        doc = json.loads(data)
    except (ValueError, struct.error):
        return []
    if not isinstance(doc, dict):
        return []
    items = [i for key in ("buffers", "images") if isinstance(doc.get(key), list) for i in doc[key]]
    return [
        i["uri"]
        for i in items
        if isinstance(i, dict) and isinstance(i.get("uri"), str) and not i["uri"].startswith("data:")
    ]


def _read_points(path: Path) -> Mesh:
    """A point cloud through open3d (PCD, XYZ, PTS, ...): points, and colours where the file has them."""
    import open3d as o3d

    cloud = o3d.io.read_point_cloud(str(path))
    points = np.asarray(cloud.points, dtype=np.float32)
    if not len(points):
        raise InputError("holds no points that open3d could read", path)
    colors = None
    if cloud.has_colors():
        colors = np.clip(np.round(np.asarray(cloud.colors) * 255), 0, 255).astype(np.uint8)
    return Mesh(points, colors=colors)


# ------------------------------------------------------------------------------------------ writing


def ply_fields(vertices: np.ndarray, colors: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The ``x y z`` (and, with ``colors``, ``red green blue``) vertex fields of :func:`write_ply`,
    in the arrays' own dtypes."""
    fields = {"x": vertices[:, 0], "y": vertices[:, 1], "z": vertices[:, 2]}
    if colors is not None:
        fields.update(red=colors[:, 0], green=colors[:, 1], blue=colors[:, 2])
    return fields


def write_ply(
    path: str | Path,
    vertex_fields: dict[str, np.ndarray],
    faces: np.ndarray | None = None,
    comments: tuple[str, ...] = (),
    face_index_type: str = "i4",
    texture: Texture | None = None,
) -> None:
    """Write a binary little-endian PLY atomically.

    ``vertex_fields`` maps property names to 1-D arrays of equal length (their dtype gives the PLY
    type, in the given order); ``faces`` is (F, 3) and is written as ``list uchar int vertex_indices``.
    A ``texture`` is written as MeshLab writes one: a face list ``texcoord`` of six floats and a
    ``TextureFile`` comment naming its image, a PNG written beside (``<stem>_texture.png``).
    """
    n = len(next(iter(vertex_fields.values())))
    dt = np.dtype([(k, "<" + np.asarray(v).dtype.str[1:]) for k, v in vertex_fields.items()])
    records = np.empty(n, dtype=dt)
    for k, v in vertex_fields.items():
        records[k] = v
    lines = [
        "ply",
        "format binary_little_endian 1.0",
        *(f"comment {c}" for c in comments),
    ]
    image_path = None
    if texture is not None:
        image_path = Path(path).with_name(Path(path).stem + "_texture.png")
        lines.append(f"comment TextureFile {image_path.name}")
    lines.append(f"element vertex {n}")
    lines += [f"property {_NUMPY_TO_PLY[dt[k].str[1:]]} {k}" for k in dt.names]
    face_rec = None
    if faces is not None and len(faces):
        faces = np.asarray(faces)
        layout = [("n", "u1"), ("v", "<" + face_index_type, (3,))]
        if texture is not None:
            layout += [("m", "u1"), ("t", "<f4", (6,))]
        face_rec = np.empty(len(faces), dtype=layout)
        face_rec["n"] = 3
        face_rec["v"] = faces
        lines += [
            f"element face {len(faces)}",
            f"property list uchar {_NUMPY_TO_PLY[face_index_type]} vertex_indices",
        ]
        if texture is not None:
            face_rec["m"] = 6
            face_rec["t"] = texture.uv.reshape(-1, 6)
            lines.append("property list uchar float texcoord")
    if image_path is not None:
        import cv2

        ok, png = cv2.imencode(".png", np.ascontiguousarray(texture.image[:, :, ::-1]))
        if not ok:
            raise OSError(f"PNG encoding failed for {image_path}")
        write_bytes(image_path, png.tobytes())
    lines.append("end_header")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(("\n".join(lines) + "\n").encode("ascii"))
        fh.write(records.tobytes())
        if face_rec is not None:
            fh.write(face_rec.tobytes())


def write_labelled_ply(
    path: str | Path,
    vertices: np.ndarray,
    faces: np.ndarray | None,
    labels: np.ndarray,
    confidence: np.ndarray | None = None,
) -> None:
    """Write a mesh with palette colours and an ``int label`` (nyu40 id) per vertex, and a
    ``float confidence`` in [0, 1] when given.

    Readable by MeshLab, CloudCompare, open3d, trimesh and plyfile; the layout is that of ScanNet's
    ``_vh_clean_2.labels.ply`` without alpha and with an int (not ushort) label, which open3d reads too.
    """
    labels = np.asarray(labels)
    if labels.shape != (len(vertices),):
        raise ValueError(f"{len(labels)} labels for {len(vertices)} vertices")
    rgb = palette_colors(labels)
    fields = {**ply_fields(np.asarray(vertices, np.float32), rgb), "label": labels.astype(np.int32)}
    if confidence is not None:
        fields["confidence"] = np.asarray(confidence, np.float32)
    write_ply(path, fields, faces, comments=("jpseg labels (nyu40 ids)",))
