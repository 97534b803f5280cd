"""Preview images: an oblique bird's-eye view of a mesh with its ceiling cut away, and a legend.

Faces whose centre lies in the top :data:`CUT` of the mesh's height are dropped (the ceiling and
the tops of the walls), and faces seen from behind are peeled away (the near walls of a room,
whose faces point inwards), so the camera looks into the room like a doll's house; the view is
zoomed so that the mesh itself (not its bounding box) fills the frame. A labelled preview gets a
legend strip below it: the colour, name and share of the vertices of every class present.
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
FIT_POINTS = 50_000  # vertices projected to fit the zoom (a regular subsample of larger meshes)
STRAY = 0.002  # share of the projected vertices on each side that the frame may leave out
LEGEND_ROW = 34  # pixels per row of the legend strip


def preview_camera(vertices: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """(intrinsic, camera-to-world) looking down at the vertices' bounding box at an angle, zoomed
    and centred so that the vertices' projection fills the image (all but the outermost
    :data:`STRAY` of them on each side, which debris floating off a scan would otherwise claim)."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = (lo + hi) / 2
    radius = max(float(np.linalg.norm(hi - lo)) / 2, 1e-3)
    half = np.radians(FIELD_OF_VIEW) / 2
    el, az = np.radians(ELEVATION), np.radians(AZIMUTH)
    direction = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    pose = look_at(centre + direction * radius / np.sin(half), centre)
    step = max(1, len(vertices) // FIT_POINTS)
    cam = (np.asarray(vertices[::step], np.float64) - pose[:3, 3]) @ pose[:3, :3]  # in front: z > 0
    xy = cam[:, :2] / cam[:, 2:]
    first, last = np.percentile(xy, [100 * STRAY, 100 * (1 - STRAY)], axis=0)
    span = np.maximum(last - first, 1e-9)
    f = 0.96 * min(width / span[0], height / span[1])
    mid = (last + first) / 2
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
    hits = front_hits(caster, rays)
    shaded = Shader(kept, colors, None).shade(hits, rays[..., 3:])
    if colors is None:
        return _on_white(shaded.color, hits.hit)
    flat = shaded.color.reshape(-1, 3)
    lit = headlight(hits.normal.reshape(-1, 3), rays[..., 3:].reshape(-1, 3), flat).reshape(height, width, 3)
    return _on_white(lit, hits.hit)


def front_hits(caster: RayCaster, rays: np.ndarray, peels: int = PEELS) -> Hits:
    """The first front-facing faces that ``rays`` (..., 6) hit: a ray that hits a face from behind
    goes on through it, up to ``peels`` times (a browser that culls back faces shows the same)."""
    hits = caster.cast_rays(rays)
    triangle, bary, depth, normal = (
        hits.triangle.copy(),
        hits.bary.copy(),
        hits.depth.copy(),
        hits.normal.copy(),
    )
    for _ in range(peels):
        back = back_facing(Hits(triangle, bary, depth, normal), rays[..., 3:])
        if not back.any():
            break
        again = rays[back].copy()
        again[:, :3] += again[:, 3:] * (depth[back] + 1e-4)[:, None]
        more = caster.cast_rays(again)
        triangle[back], bary[back], normal[back] = more.triangle, more.bary, more.normal
        depth[back] = depth[back] + 1e-4 + more.depth
    return Hits(triangle, bary, depth, normal)


def _on_white(image: np.ndarray, hit: np.ndarray) -> np.ndarray:
    image = image.copy()
    image[~hit] = 255
    return image


def write_preview(path: str | Path, image: np.ndarray) -> None:
    """Write a preview image as PNG, atomically."""
    write_png(Path(path), image)


def legend_strip(labels: np.ndarray, width: int, shown: np.ndarray | None = None) -> np.ndarray:
    """An RGB strip (rows of :data:`LEGEND_ROW` pixels, ``width`` wide) with a swatch, the name and
    the share of ``labels`` (nyu40 ids per vertex) of every id present in ``labels`` or in
    ``shown`` (more labels drawn beside it: predictions next to their ground truth), in id order."""
    import cv2

    from jpseg.classes import NYU40_NAMES, palette_colors

    ids = np.unique(np.concatenate([np.asarray(labels), [] if shown is None else np.asarray(shown)]))
    ids = ids[(ids >= 0) & (ids < len(NYU40_NAMES))].astype(np.int64)
    total = max(len(labels), 1)
    shares = np.bincount(
        np.clip(np.asarray(labels, np.int64), 0, len(NYU40_NAMES)), minlength=len(NYU40_NAMES) + 1
    )
    per_row = max(1, width // 240)
    cell = width // per_row
    out = np.full((max(1, -(-len(ids) // per_row)) * LEGEND_ROW + 8, width, 3), 255, np.uint8)
    for k, (nyu, colour) in enumerate(zip(ids, palette_colors(ids), strict=True)):
        x, y = (k % per_row) * cell + 12, (k // per_row) * LEGEND_ROW + 8
        cv2.rectangle(out, (x, y), (x + 24, y + 24), tuple(int(c) for c in colour), -1)
        cv2.rectangle(out, (x, y), (x + 24, y + 24), (0, 0, 0), 1)
        text = f"{NYU40_NAMES[nyu]} {100 * shares[nyu] / total:.1f}%"
        cv2.putText(out, text, (x + 32, y + 19), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    return out
