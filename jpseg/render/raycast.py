"""The one ray caster of jpseg: open3d's ``RaycastingScene`` (Embree) over a triangle mesh.

Camera conventions (DESIGN.md section 4): a pose is camera-to-world; the camera looks along +z with
+x right and +y down (OpenCV). Pixel ``(row i, column j)`` has its centre at image coordinates
``(x, y) = (j, i)``, so a camera point ``p`` projects to the pixel ``round(K p / (K p)_z)``, as
OpenCV and ScanNet's calibrations assume. (open3d's ``create_rays_pinhole`` puts pixel centres at
``+0.5`` instead, which is why the rays are built here.)
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import open3d as o3d
import open3d.core as o3c

from jpseg.errors import InputError


@dataclass(frozen=True)
class Hits:
    """What the rays hit, per ray (``shape`` is the rays' shape without the last axis).

    ``triangle`` int64 face index (-1 on a miss); ``bary`` float32 weights of the face's three
    vertices ``faces[triangle]`` (zero on a miss), so ``bary @ vertices[faces[triangle]]`` is the hit
    point; ``depth`` float32 ray parameter of the hit (the camera z-depth for :meth:`RayCaster.cast`,
    inf on a miss); ``normal`` float32 unit world face normal following the face winding (zero on a
    miss).
    """

    triangle: np.ndarray
    bary: np.ndarray
    depth: np.ndarray
    normal: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        """Boolean mask of the rays that hit a face."""
        return self.triangle >= 0

    @property
    def shape(self) -> tuple[int, ...]:
        return self.triangle.shape


@lru_cache(maxsize=8)
def _camera_directions(key: tuple[float, ...], width: int, height: int) -> np.ndarray:
    """Camera-frame ray directions ``K^-1 [j, i, 1]`` (z = 1) for every pixel, (H, W, 3) float64."""
    inverse = np.linalg.inv(np.asarray(key, dtype=np.float64).reshape(3, 3))
    jj, ii = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    pixels = np.stack([jj, ii, np.ones_like(jj)], axis=-1)
    directions = pixels @ inverse.T
    directions.setflags(write=False)
    return directions


def pinhole_rays(intrinsic: np.ndarray, camera_to_world: np.ndarray, width: int, height: int) -> np.ndarray:
    """Rays (H, W, 6) float32 ``(origin, direction)`` of a pinhole camera.

    Directions are not normalised: each has camera-frame z = 1, so a ray parameter is a z-depth.
    """
    intrinsic = np.asarray(intrinsic, dtype=np.float64)
    pose = np.asarray(camera_to_world, dtype=np.float64)
    if intrinsic.shape != (3, 3) or pose.shape != (4, 4):
        raise ValueError(f"intrinsic must be 3x3 and pose 4x4, got {intrinsic.shape} and {pose.shape}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    directions = _camera_directions(tuple(intrinsic.ravel().tolist()), int(width), int(height))
    rays = np.empty((height, width, 6), dtype=np.float32)
    rays[..., :3] = pose[:3, 3]
    rays[..., 3:] = directions @ pose[:3, :3].T
    return rays


class RayCaster:
    """Casts rays against one triangle mesh; build it once per mesh and cast many views.

    ``nthreads=0`` lets open3d choose (``open3d.utility.get_max_threads()``).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, nthreads: int = 0):
        vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        faces = np.asarray(faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise InputError(f"vertices must be an (N, 3) array, got shape {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise InputError(f"a ray caster needs (F, 3) triangles, got shape {faces.shape}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise InputError("face vertex indices are out of range")
        self.vertices = vertices
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.nthreads = int(nthreads)
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=self.nthreads)
        self._scene.add_triangles(o3c.Tensor(vertices), o3c.Tensor(self.faces.astype(np.uint32)))

    @property
    def num_faces(self) -> int:
        return len(self.faces)

    def cast_rays(self, rays: np.ndarray) -> Hits:
        """Cast arbitrary rays (..., 6) ``(origin, direction)``; ``depth`` is the ray parameter ``t``
        of the hit point ``origin + t * direction``."""
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        if rays.ndim < 1 or rays.shape[-1] != 6:
            raise ValueError(f"rays must have a last axis of 6, got shape {rays.shape}")
        shape = rays.shape[:-1]
        result = self._scene.cast_rays(o3c.Tensor(rays.reshape(-1, 6)), nthreads=self.nthreads)
        ids = result["primitive_ids"].numpy()
        hit = ids != o3d.t.geometry.RaycastingScene.INVALID_ID
        triangle = np.where(hit, ids.astype(np.int64), -1)
        uv = result["primitive_uvs"].numpy()
        bary = np.empty((len(ids), 3), dtype=np.float32)
        bary[:, 0] = 1.0 - uv[:, 0] - uv[:, 1]
        bary[:, 1:] = uv
        bary[~hit] = 0.0
        depth = result["t_hit"].numpy()
        depth[~hit] = np.inf
        normal = result["primitive_normals"].numpy()
        normal[~hit] = 0.0
        return Hits(
            triangle=triangle.reshape(shape),
            bary=bary.reshape(*shape, 3),
            depth=depth.reshape(shape),
            normal=normal.reshape(*shape, 3),
        )

    def cast(self, intrinsic: np.ndarray, camera_to_world: np.ndarray, width: int, height: int) -> Hits:
        """Render one pinhole view: per-pixel hits (H, W) with ``depth`` the camera z-depth."""
        return self.cast_rays(pinhole_rays(intrinsic, camera_to_world, width, height))

    def hit_points(self, hits: Hits) -> np.ndarray:
        """World coordinates (..., 3) of the hit points, reconstructed from the barycentric weights
        (NaN on misses)."""
        corners = self.vertices[self.faces[np.maximum(hits.triangle, 0)]]
        points = np.einsum("...k,...kc->...c", hits.bary, corners)
        points[~hits.hit] = np.nan
        return points
