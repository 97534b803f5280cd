"""The one ray caster of jpseg: open3d's ``RaycastingScene`` (Embree) over a triangle mesh.

Camera conventions (DESIGN.md section 4): a pose is camera-to-world; the camera looks along +z with
+x right and +y down (OpenCV). Pixel ``(row i, column j)`` has its centre at image coordinates
``(x, y) = (j, i)``, so a camera point ``p`` projects to the pixel ``round(K p / (K p)_z)``, as
OpenCV and ScanNet's calibrations assume. (open3d's ``create_rays_pinhole`` puts pixel centres at
``+0.5``; :func:`pinhole_rays` shifts the principal point to make up for it.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
import open3d.core as o3c

from jpseg.compiled import kernel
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


def pinhole_rays(intrinsic: np.ndarray, camera_to_world: np.ndarray, width: int, height: int) -> np.ndarray:
    """Rays (..., H, W, 6) float32 ``(origin, direction)`` of pinhole cameras with poses (..., 4, 4).

    Directions are not normalised: each has camera-frame z = 1, so a ray parameter is a z-depth.
    Built by open3d's ``create_rays_pinhole`` with the principal point moved by half a pixel, since
    open3d puts pixel centres at ``+0.5``.
    """
    k = np.array(intrinsic, dtype=np.float64)
    poses = np.asarray(camera_to_world, dtype=np.float64)
    if k.shape != (3, 3) or poses.shape[-2:] != (4, 4):
        raise ValueError(f"intrinsic must be 3x3 and poses (..., 4, 4), got {k.shape} and {poses.shape}")
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    k[0, 2] += 0.5
    k[1, 2] += 0.5
    k_tensor = o3c.Tensor(k)
    extrinsics = np.linalg.inv(poses.reshape(-1, 4, 4))  # world-to-camera

    def one(extrinsic: np.ndarray) -> np.ndarray:
        rays = o3d.t.geometry.RaycastingScene.create_rays_pinhole(
            k_tensor, o3c.Tensor(extrinsic), width, height
        )
        return rays.numpy()

    if poses.ndim == 2:
        return one(extrinsics[0])
    out = np.empty((len(extrinsics), height, width, 6), dtype=np.float32)
    for i, extrinsic in enumerate(extrinsics):
        out[i] = one(extrinsic)
    return out.reshape(*poses.shape[:-2], height, width, 6)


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
        if len(faces) >= 2**31:
            raise InputError(f"{len(faces)} faces: at most 2**31 - 1 are supported")
        self.vertices = vertices
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        self.nthreads = int(nthreads)
        self._scene = o3d.t.geometry.RaycastingScene(nthreads=self.nthreads)
        self._scene.add_triangles(o3c.Tensor(vertices), o3c.Tensor(self.faces.astype(np.uint32)))

    def cast_rays(self, rays: np.ndarray) -> Hits:
        """Cast arbitrary rays (..., 6) ``(origin, direction)``; ``depth`` is the ray parameter ``t``
        of the hit point ``origin + t * direction``."""
        rays = np.ascontiguousarray(rays, dtype=np.float32)
        if rays.ndim < 1 or rays.shape[-1] != 6:
            raise ValueError(f"rays must have a last axis of 6, got shape {rays.shape}")
        shape = rays.shape[:-1]
        result = self._scene.cast_rays(o3c.Tensor.from_numpy(rays.reshape(-1, 6)), nthreads=self.nthreads)
        # A miss has primitive id INVALID_ID (2**32 - 1, i.e. -1 as int32), uv 0, normal 0, t inf.
        ids = result["primitive_ids"].numpy().view(np.int32)
        triangle, bary = np.empty(len(ids), np.int64), np.empty((len(ids), 3), np.float32)
        _triangles_and_weights(ids, result["primitive_uvs"].numpy(), triangle, bary)
        return Hits(
            triangle=triangle.reshape(shape),
            bary=bary.reshape(*shape, 3),
            depth=result["t_hit"].numpy().reshape(shape),
            normal=result["primitive_normals"].numpy().reshape(*shape, 3),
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


@kernel()
def _triangles_and_weights(ids, uv, triangle, bary) -> None:
    """open3d's hits as ``Hits`` wants them: int64 face ids (-1 on a miss) and the weights
    ``(1 - u - v, u, v)`` of the face's three corners in float32 (0 on a miss), in one pass."""
    for i in range(len(ids)):
        triangle[i] = ids[i]
        u, v = uv[i, 0], uv[i, 1]
        bary[i, 0] = (np.float32(1.0 if ids[i] >= 0 else 0.0) - u) - v
        bary[i, 1] = u
        bary[i, 2] = v
