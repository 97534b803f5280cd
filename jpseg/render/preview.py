"""Preview images: an oblique bird's-eye view of a mesh with its ceiling cut away.

Faces whose centre lies in the top :data:`CUT` of the mesh's height are dropped (the ceiling and
the tops of the walls), and faces seen from behind are peeled away (the near walls of a room,
whose faces point inwards), so the camera looks into the room like a doll's house.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jpseg.errors import InputError
from jpseg.render.cameras import look_at
from jpseg.render.coverage import back_facing
from jpseg.render.images import Shader, headlight, write_png
from jpseg.render.raycast import Hits, RayCaster, pinhole_rays

CUT = 0.15  # fraction of the height range cut away at the top
ELEVATION = 55.0  # degrees above the horizon
AZIMUTH = 225.0  # degrees about +z of the camera's position around the scene, 0 = +x
FIELD_OF_VIEW = 50.0  # degrees; sets the distance (perspective), the image is then zoomed to fit
PEELS = 4  # back-facing layers looked through at most


def preview_camera(vertices: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(intrinsic, camera-to-world) looking down at the vertices' bounding box at an angle, zoomed
    and centred so that the box's projection fills the image."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    half = np.radians(FIELD_OF_VIEW) / 2
    el, az = np.radians(ELEVATION), np.radians(AZIMUTH)
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pose = look_at(centre + direction * radius / np.sin(half), centre)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    cam = (corners - pose[:3, 3]) @ pose[:3, :3]  # the sphere lies in front, so z > 0
    xy = cam[:, :2] / cam[:, 2:]
    span = np.maximum(xy.max(axis=0) - xy.min(axis=0), 1e-9)
    f = 0.96 * min(width / span[0], height / span[1])
    mid = (xy.max(axis=0) + xy.min(axis=0)) / 2
    intrinsic = np.array(
        [[f, 0.0, (width - 1) / 2 - f * mid[0]], [0.0, f, (height - 1) / 2 - f * mid[1]], [0.0, 0.0, 1.0]]
    )
    return intrinsic, pose


def render_preview(
    vertices: np.ndarray,
    faces: np.ndarray,
    colors: np.ndarray | None,
    width: int = 1280,
    height: int = 960,
    nthreads: int = 0,
) -> np.ndarray:
    """RGB (H, W, 3) uint8 preview of a mesh coloured by ``colors`` (N, 3) (grey if None), lit by a
    light at the camera, on a white background."""
    vertices = np.asarray(vertices, dtype=np.float32)
    faces = np.asarray(faces)
    if len(faces) == 0:
        raise InputError("a preview needs a triangle mesh; this one has no faces")
    z = vertices[:, 2]
    top = z.min() + (1 - CUT) * (z.max() - z.min())
    kept = faces[vertices[faces, 2].mean(axis=1) < top]
    if len(kept) == 0:
        kept = faces
    caster = RayCaster(vertices, kept, nthreads)
    intrinsic, pose = preview_camera(vertices[np.unique(kept)], width, height)
    rays = pinhole_rays(intrinsic, pose, width, height)
    hits = caster.cast_rays(rays)
    triangle, bary, depth, normal = (
        hits.triangle.copy(),
        hits.bary.copy(),
        hits.depth.copy(),
        hits.normal.copy(),
    )
    for _ in range(PEELS):
        back = back_facing(Hits(triangle, bary, depth, normal), rays[..., 3:])
        if not back.any():
            break
        again = rays[back].copy()
        again[:, :3] += again[:, 3:] * (depth[back] + 1e-4)[:, None]
        more = caster.cast_rays(again)
        triangle[back], bary[back], normal[back] = more.triangle, more.bary, more.normal
        depth[back] = depth[back] + 1e-4 + more.depth
    hits = Hits(triangle, bary, depth, normal)
    shaded = Shader(kept, colors, None).shade(hits, rays[..., 3:])
    if colors is None:
        return _on_white(shaded.color, hits.hit)
    flat = shaded.color.reshape(-1, 3)
    lit = headlight(normal.reshape(-1, 3), rays[..., 3:].reshape(-1, 3), flat).reshape(height, width, 3)
    return _on_white(lit, hits.hit)


def _on_white(image: np.ndarray, hit: np.ndarray) -> np.ndarray:
    image = image.copy()
    image[~hit] = 255
    return image


def write_preview(path: str | Path, image: np.ndarray) -> None:
    """Write a preview image as PNG, atomically."""
    write_png(Path(path), image)
