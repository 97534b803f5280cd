"""What the browser draws of a scene: its mesh (decimated with open3d's quadric decimation past a
face budget) or its points (every k-th past it), the original vertex each drawn vertex stands for,
the previews' headlight shading, the previews' camera, and the vertex a click's ray picks.

Each vertex of a decimated mesh takes the layers of the original vertex nearest to it, and a click
reports that vertex; the browser culls back faces (the near walls of a room, seen from outside), so
picking looks through them as the previews do.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from jpseg.geometry import vertex_normals
from jpseg.io.mesh import Mesh
from jpseg.render.images import headlight
from jpseg.render.preview import front_hits, preview_camera

POINT_SPACING = 1.5  # a drawn point's size, in median distances to the nearest other point
MARGIN = 1.05  # the starting view's field of view over the previews' (a browser's window is rarely 4:3)


@dataclass
class Drawn:
    """A scene as drawn: ``vertices`` (M, 3) float32, ``faces`` (F, 3) int64 (none for points),
    ``source`` (M,) the original vertex of each, ``normals`` (M, 3), ``point_size`` in metres (for
    points), and ``note``: how it was reduced for the browser, None when it was not."""

    vertices: np.ndarray
    faces: np.ndarray
    source: np.ndarray
    normals: np.ndarray
    point_size: float
    note: str | None

    @property
    def is_points(self) -> bool:
        return len(self.faces) == 0

    def visible_faces(self, shown: np.ndarray) -> np.ndarray:
        """The faces whose three vertices are ``shown`` (a mask of the drawn vertices)."""
        return self.faces[shown[self.faces].all(axis=1)]


def drawn(mesh: Mesh, max_faces: int) -> Drawn:
    """``mesh`` (metres, z up) as the browser draws it: at most ``max_faces`` faces, or points."""
    n = mesh.num_vertices
    if mesh.is_point_cloud:
        step = -(-n // max_faces)
        source = np.arange(0, n, step)
        note = f"{len(source):,} of {n:,} points drawn (every {step}th)" if step > 1 else None
        vertices = mesh.vertices[source]
        return Drawn(
            vertices, np.zeros((0, 3), np.int64), source, np.zeros_like(vertices), _spacing(vertices), note
        )
    if len(mesh.faces) <= max_faces:
        vertices, faces, source, note = mesh.vertices, mesh.faces.astype(np.int64), np.arange(n), None
    else:
        vertices, faces, source = _decimated(mesh, max_faces)
        note = (
            f"decimated for viewing: {len(faces):,} of {len(mesh.faces):,} faces (open3d); each vertex "
            "shows, and a click reports, the nearest original vertex"
        )
    return Drawn(vertices, faces, source, vertex_normals(vertices, faces), 0.0, note)


def _decimated(mesh: Mesh, max_faces: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    import open3d as o3d
    from scipy.spatial import cKDTree

    full = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(mesh.vertices.astype(np.float64)),
        o3d.utility.Vector3iVector(mesh.faces.astype(np.int32)),
    )
    small = full.simplify_quadric_decimation(target_number_of_triangles=max_faces)
    vertices = np.asarray(small.vertices, np.float32)
    _, source = cKDTree(mesh.vertices).query(vertices)
    return vertices, np.asarray(small.triangles, np.int64), source.astype(np.int64)


def _spacing(points: np.ndarray) -> float:
    """:data:`POINT_SPACING` times the median distance to the nearest other point (of a sample)."""
    from scipy.spatial import cKDTree

    sample = points[:: max(1, len(points) // 20_000)]
    if len(sample) < 2:
        return 0.01
    distance, _ = cKDTree(points).query(sample, k=2)
    return float(POINT_SPACING * max(np.median(distance[:, 1]), 1e-4))


def camera(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """(position, look-at point, vertical field of view in radians) of the previews' camera: the
    whole scene from above at an angle, framed as the previews frame it in a 4:3 view. The previews
    zoom and shift their image to fit the scene; the browser's camera takes the zoom as its field
    of view and looks at the point the preview centres."""
    width, height = 1280, 960
    intrinsic, pose = preview_camera(np.asarray(vertices, np.float64), width, height)
    focal, eye = intrinsic[0, 0], pose[:3, 3]
    centred = np.array([(width - 1) / 2 - intrinsic[0, 2], (height - 1) / 2 - intrinsic[1, 2], focal])
    distance = np.linalg.norm((vertices.min(axis=0) + vertices.max(axis=0)) / 2 - eye)
    look_at = eye + pose[:3, :3] @ centred / np.linalg.norm(centred) * distance
    return eye, look_at, float(2 * np.arctan(MARGIN * height / 2 / focal))


def shaded(scene: Drawn, colors: np.ndarray, view: np.ndarray) -> np.ndarray:
    """Per drawn vertex, ``colors`` (of the original vertices) lit as the previews light them, by a
    light along the viewing direction ``view`` (3,); points keep their colours."""
    colors = colors[scene.source]
    if scene.is_points:
        return colors
    return headlight(
        scene.normals, np.broadcast_to(np.asarray(view, np.float32), scene.normals.shape), colors
    )


def pick(scene: Drawn, shown: np.ndarray, origin: np.ndarray, direction: np.ndarray) -> int | None:
    """The original vertex that a click's ray (``origin``, ``direction``) picks among the drawn
    vertices ``shown`` (mask): of a mesh, the vertex nearest the hit of the first front face hit; of
    points, the nearest along the ray within a point's size of it. None on a miss."""
    origin, direction = np.asarray(origin, np.float64), np.asarray(direction, np.float64)
    direction = direction / max(np.linalg.norm(direction), 1e-12)
    if scene.is_points:
        index = np.flatnonzero(shown)
        rel = scene.vertices[index] - origin
        along = rel @ direction
        off = np.linalg.norm(rel - along[:, None] * direction, axis=1)
        near = np.flatnonzero((along > 0) & (off < scene.point_size))
        return None if not len(near) else int(scene.source[index[near[np.argmin(along[near])]]])
    faces = scene.visible_faces(shown)
    if not len(faces):
        return None
    from jpseg.render.raycast import RayCaster

    hits = front_hits(RayCaster(scene.vertices, faces), np.concatenate([origin, direction])[None])
    if not hits.hit[0]:
        return None
    corner = faces[hits.triangle[0], int(np.argmax(hits.bary[0]))]
    return int(scene.source[corner])
