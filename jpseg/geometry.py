"""Mesh-level maths shared by the stages: vertex normals, the up axis and unit scale of a bare
mesh, and hints that a mesh is not in jpseg's frame (metres, z up)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from jpseg.io.mesh import Mesh


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals (N, 3) float32: each face adds its cross product (twice its
    area times its unit normal) to its three vertices, then each sum is normalised. Degenerate
    faces add nothing; a vertex with no usable face (or a point cloud) gets (0, 0, 0), never NaN.
    (The original weighted by squared area and could produce NaN.)"""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    acc = np.zeros_like(v)
    if len(f):
        cross = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        cross[~np.isfinite(cross).all(axis=1)] = 0.0
        for k in range(3):
            for d in range(3):
                acc[:, d] += np.bincount(f[:, k], weights=cross[:, d], minlength=len(v))
    norm = np.linalg.norm(acc, axis=1, keepdims=True)
    out = np.divide(acc, norm, out=np.zeros_like(acc), where=norm > 1e-20)
    return out.astype(np.float32)


#: neighbours of a point that its estimated normal fits a plane to (within :data:`NORMAL_RADIUS` m)
NORMAL_NEIGHBOURS = 30
NORMAL_RADIUS = 0.1
#: metres above the floor from where a point cloud's normals are turned to face: a scanner's height
VIEWPOINT_HEIGHT = 1.5


def point_normals(points: np.ndarray) -> np.ndarray:
    """Unit normals (N, 3) float32 of a point cloud of a room (metres, z up): the least-squares plane
    of each point's :data:`NORMAL_NEIGHBOURS` nearest neighbours within :data:`NORMAL_RADIUS` (PCA,
    open3d), turned to face a viewpoint :data:`VIEWPOINT_HEIGHT` above the floor at the middle of
    the room, as a mesh reconstructed from a scan faces the scanner: floors up, walls into the room.
    A point with too few neighbours for a plane gets (0, 0, 0)."""
    import open3d as o3d

    xyz = np.asarray(points, np.float64)
    cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    cloud.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(radius=NORMAL_RADIUS, max_nn=NORMAL_NEIGHBOURS)
    )
    normals = np.asarray(cloud.normals, np.float64)
    if len(normals) != len(xyz):
        return np.zeros((len(xyz), 3), np.float32)
    lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    viewpoint = np.array(
        [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, np.percentile(xyz[:, 2], 2) + VIEWPOINT_HEIGHT]
    )
    facing = np.einsum("ij,ij->i", normals, viewpoint - xyz)
    normals[facing < 0] *= -1
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, length, out=np.zeros_like(normals), where=length > 0.5).astype(np.float32)


def surface_normals(mesh: Mesh) -> np.ndarray:
    """A mesh's area-weighted vertex normals; a point cloud's estimated ones (:func:`point_normals`)."""
    return point_normals(mesh.vertices) if mesh.is_point_cloud else vertex_normals(mesh.vertices, mesh.faces)


#: formats whose specification fixes the up axis
Y_UP_FORMATS = (".glb", ".gltf")


def choose_up(mesh: Mesh, scale: float = 1.0) -> tuple[str, str]:
    """The up axis of a bare mesh (``"z"`` or ``"y"``) and, in words, why: glTF is y-up by its
    specification; another mesh is up along the axis its floor faces (the larger area of faces
    within 10 cm of the bottom and facing along that axis, in metres after ``scale``); a point
    cloud, with no faces to find its floor by, is taken as z-up, as scanners write them."""
    suffix = mesh.path.suffix.lower() if mesh.path is not None else ""
    if suffix in Y_UP_FORMATS:
        return "y", f"{suffix[1:].upper()} files are y-up by the glTF specification"
    if mesh.is_point_cloud:
        return "z", "a point cloud has no faces to find its floor by; z, as scanners write them"
    v = np.asarray(mesh.vertices, np.float64) * scale
    along_y, along_z = _floor_area(v, mesh.faces, 1), _floor_area(v, mesh.faces, 2)
    if along_y > along_z:
        return (
            "y",
            f"its floor faces along y ({along_y:.1f} m² of flat bottom against {along_z:.1f} m² along z)",
        )
    return "z", f"its floor faces along z ({along_z:.1f} m² of flat bottom against {along_y:.1f} m² along y)"


def orientation_warnings(mesh: Mesh, up_given: bool = False) -> list[str]:
    """Hints that a bare mesh is not in metres with z up, as jpseg assumes: its extent, and, where
    z was given as its up axis (``up_given``), a floor that faces along y."""
    out = []
    extent = mesh.vertices.max(0) - mesh.vertices.min(0)
    if extent.max() > 100:
        out.append(
            f"the mesh is {extent.max():.0f} units across: if it is in millimetres or centimetres, "
            "pass --scale 0.001 or --scale 0.01"
        )
    if up_given and len(mesh.faces) and choose_up(mesh)[0] == "y":
        out.append(
            "the largest flat surface at the bottom faces along y, not z: if the mesh is y-up, pass --up y"
        )
    return out


def _floor_area(vertices: np.ndarray, faces: np.ndarray, axis: int, band: float = 0.1) -> float:
    """Area of faces lying within ``band`` of the minimum along ``axis`` with normals along it: the
    floor, when ``axis`` points up."""
    return float(np.abs(_floor_normals(vertices, faces, axis, band)).sum() / 2)


def _floor_normals(vertices: np.ndarray, faces: np.ndarray, axis: int, band: float) -> np.ndarray:
    """The ``axis`` component of the cross products (twice the area, signed by the winding) of the
    faces lying within ``band`` of the minimum along ``axis`` with normals along it."""
    v = np.asarray(vertices, np.float64)
    tri = v[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    along = np.abs(cross[:, axis]) > 0.9 * np.maximum(np.linalg.norm(cross, axis=1), 1e-20)
    low = tri[:, :, axis].max(axis=1) < v[:, axis].min() + band
    return cross[along & low, axis]


def floor_faces_down(vertices: np.ndarray, faces: np.ndarray, band: float = 0.1) -> bool:
    """Whether a room mesh (metres, z up) is wound inside out: most of its floor's area faces down.
    ScanNet's meshes face into the room; the renderer culls back faces and the normals follow the
    winding, so such a mesh would be seen by no view and have its normals reversed."""
    if not len(faces):
        return False
    z = _floor_normals(vertices, faces, 2, band)
    return bool(-z[z < 0].sum() > 2 * z[z > 0].sum())


def fill_uncovered(xyz: np.ndarray, labels: np.ndarray, covered: np.ndarray) -> np.ndarray:
    """``labels`` with every vertex outside ``covered`` given its nearest covered vertex's label
    (unchanged when all or none are covered)."""
    labels = labels.copy()
    if covered.any() and not covered.all():
        _, nearest = cKDTree(xyz[covered]).query(xyz[~covered])
        labels[~covered] = labels[covered][nearest]
    return labels


def to_metres_z_up(vertices: np.ndarray, up: str, scale: float) -> np.ndarray:
    """Vertices (N, 3) of a mesh with ``up`` axis and unit ``scale`` in metres, z up (float64).
    y-up (x, y, z) becomes (x, -z, y): a right-handed rotation about x."""
    v = np.asarray(vertices, np.float64) * scale
    if up == "y":
        v = np.stack([v[:, 0], -v[:, 2], v[:, 1]], axis=1)
    return v
