"""Read any mesh into one structure; write PLY files (labelled meshes, ScanNet-style meshes).

PLY goes through a numpy fast path for the binary triangle layout ScanNet uses and through
plyfile for everything else (ASCII, big-endian, polygons); OBJ/OFF/STL/GLB go through trimesh.
"""

from __future__ import annotations

import re
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from jpseg.classes import palette_colors
from jpseg.errors import InputError
from jpseg.io.atomic import atomic_path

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
class Mesh:
    """A triangle mesh or a point cloud (``faces`` with zero rows).

    vertices: (N, 3) float32 metres; faces: (F, 3) int32; colors: (N, 3) uint8 or None;
    labels: (N,) int32 nyu40 ids or None (from a ``label`` vertex property); confidence: (N,)
    float32 in [0, 1] or None (from a ``confidence`` property, as jpseg's labelled PLY has).
    """

    vertices: np.ndarray
    faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))
    colors: np.ndarray | None = None
    labels: np.ndarray | None = None
    path: Path | None = None
    confidence: np.ndarray | None = None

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
    if fast and face_props and not (len(face_props) == 1 and face_props[0][0] == "list"):
        fast = False
    if fast:
        mesh = _read_ply_binary(path, elements, offset)
        if mesh is not None:
            return mesh
    return _read_ply_generic(path)


def _read_ply_binary(path: Path, elements: list, offset: int) -> Mesh | None:
    """Numpy reader for binary little-endian PLY with triangle faces; None if faces are not all
    triangles (the generic reader handles polygons)."""
    data = np.memmap(path, dtype=np.uint8, mode="r")
    vertex = faces = None
    pos = offset
    for name, count, props in elements:
        if name == "face":
            _, _, cnt_t, idx_t = props[0]
            dt = np.dtype([("n", "<" + cnt_t), ("v", "<" + idx_t, (3,))])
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
            faces = arr["v"].astype(np.int32)
        elif name == "vertex":
            vertex = arr
        pos += size
    return _mesh_from_vertex_records(vertex, faces, path)


def _read_ply_generic(path: Path) -> Mesh:
    from plyfile import PlyData

    try:
        ply = PlyData.read(str(path))
        vertex = ply["vertex"].data
        faces = None
        if "face" in ply:
            face_el = ply["face"]
            prop = next(
                (p.name for p in face_el.properties if p.name in ("vertex_indices", "vertex_index")), None
            )
            if prop is None:
                raise InputError("PLY face element has no vertex_indices property", path)
            faces = _triangulate(face_el.data[prop])
    except InputError:
        raise
    except Exception as exc:  # plyfile raises many kinds on corrupt or truncated files
        raise InputError(f"cannot read PLY ({type(exc).__name__}: {exc})".replace("\n", " "), path) from None
    return _mesh_from_vertex_records(vertex, faces, path)


def _triangulate(polys: np.ndarray) -> np.ndarray:
    """Fan-triangulate a sequence of polygons (PLY list property) into (F, 3) int32."""
    if len(polys) == 0:
        return np.zeros((0, 3), np.int32)
    if polys.dtype != object and polys.ndim == 2 and polys.shape[1] == 3:
        return polys.astype(np.int32)
    tris = [np.stack([np.full(len(p) - 2, p[0]), p[1:-1], p[2:]], 1) for p in polys if len(p) >= 3]
    return np.concatenate(tris).astype(np.int32) if tris else np.zeros((0, 3), np.int32)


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
    colors = None
    visual = getattr(geom, "visual", None)
    if visual is not None and len(vertices):
        try:
            if visual.kind == "texture":
                visual = visual.to_color()
            if visual.kind in ("vertex", "face"):
                colors = np.asarray(visual.vertex_colors, dtype=np.uint8)[:, :3]
        except Exception:  # a broken texture leaves the mesh colour-free; the geometry is still usable
            print(f"warning: {path}: could not read colours; the mesh is read without them", file=sys.stderr)
            colors = None
    return Mesh(vertices, faces, colors)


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
) -> None:
    """Write a binary little-endian PLY atomically.

    ``vertex_fields`` maps property names to 1-D arrays of equal length (their dtype gives the PLY
    type, in the given order); ``faces`` is (F, 3) and is written as ``list uchar int vertex_indices``.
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
        f"element vertex {n}",
    ]
    lines += [f"property {_NUMPY_TO_PLY[dt[k].str[1:]]} {k}" for k in dt.names]
    face_rec = None
    if faces is not None and len(faces):
        faces = np.asarray(faces)
        face_rec = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<" + face_index_type, (3,))])
        face_rec["n"] = 3
        face_rec["v"] = faces
        lines += [
            f"element face {len(faces)}",
            f"property list uchar {_NUMPY_TO_PLY[face_index_type]} vertex_indices",
        ]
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
