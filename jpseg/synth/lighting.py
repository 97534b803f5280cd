"""Baked lighting and the colour a fused scan ends up with.

A real scan's vertex colours are the average of many auto-exposed, auto-white-balanced video frames:
corners and the floor under furniture are dark (ambient occlusion), surfaces near windows and lamps
are bright with soft falloff and soft shadows, every stretch of wall was fused from frames of a
different exposure, the whole scan has a colour cast (warm, on average), fusion blurs colours over a
few centimetres and leaves noise with a heavy tail.

The generator bakes that per vertex: an occupancy grid of the mesh gives ambient occlusion (rays
over the normal's hemisphere) and shadows (rays to each light, several points of the light for soft
edges); lights are the windows (area lights facing into the room), ceiling lamps and the scene's
lamps; a smooth random exposure field (and a fainter one per colour channel: the white balance of
the frames drifted too), blotches of 10-30 cm, a per-object exposure offset, a white balance (warm
on average, as real scans: ``real_scan_appearance.md``), an auto exposure and a soft shoulder that
leave few highlights clipped follow; then the saturation varies a little, colours are blurred over
mesh neighbours and noised, a few vertices far off their neighbours.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

#: Occupancy voxel size (m) and the distances (m) sampled along each occlusion ray.
VOXEL = 0.08
AO_STEPS = (0.1, 0.2, 0.35, 0.6, 0.9)
#: Unit directions (z = up in the normal's frame) of the hemisphere rays: a cosine-weighted spiral.
_K = 10
_PHI = np.arange(_K) * np.pi * (3 - np.sqrt(5))
_RHO = np.sqrt((np.arange(_K) + 0.5) / _K)
HEMISPHERE = np.stack([_RHO * np.cos(_PHI), _RHO * np.sin(_PHI), np.sqrt(1 - _RHO**2)], 1)


@dataclass(frozen=True)
class Light:
    """A light source: position, RGB power, reach (m) and, for windows, the direction it faces."""

    position: np.ndarray
    power: np.ndarray
    reach: float
    facing: np.ndarray | None = None
    size: float = 0.2


#: Margin (m) of free voxels around the mesh: every ray sample stays within it.
MARGIN = 1.2
#: Lighting is computed once per cell of this size (m) and normal direction, then spread to its vertices.
CELL = 0.05


class Occupancy:
    """Which voxels of the room's bounding box (with a free margin) hold mesh vertices; ``thick``
    also marks their neighbours, so that sparse shadow-ray samples do not step over a thin surface."""

    def __init__(self, points: np.ndarray) -> None:
        self.origin = (points.min(axis=0) - MARGIN).astype(np.float32)
        idx = ((points - self.origin) / VOXEL).astype(np.int64)
        self.shape = idx.max(axis=0) + int(MARGIN / VOXEL) + 2
        self.strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1])
        self.grid = np.zeros(int(np.prod(self.shape)), bool)
        self.grid[idx @ self.strides] = True
        self.thick = ndimage.binary_dilation(self.grid.reshape(self.shape), np.ones((3, 3, 3), bool)).ravel()

    def _index(self, points: np.ndarray) -> np.ndarray:
        q = ((points - self.origin) * (1.0 / VOXEL)).astype(np.int32)  # grids hold far fewer than 2^31 voxels
        return q[..., 0] * np.int32(self.strides[0]) + q[..., 1] * np.int32(self.strides[1]) + q[..., 2]

    def hit(self, points: np.ndarray) -> np.ndarray:
        """Occupied (True) at ``points`` (..., 3), which lie within the margin of the mesh."""
        return self.grid[self._index(points)]

    def blocks(self, points: np.ndarray) -> np.ndarray:
        """Within a voxel of an occupied one (for shadow rays)."""
        return self.thick[self._index(points)]


def _tangent_frames(normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.where(np.abs(normals[:, 2:3]) < 0.9, [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
    t = np.cross(normals, helper)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    return t, np.cross(normals, t)


def ambient_occlusion(occ: Occupancy, points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Fraction (0..1) of the hemisphere above each vertex that is open, nearer hits weighing more."""
    t, b = _tangent_frames(normals)
    start = points + normals * (VOXEL * 0.9)
    open_ = np.zeros(len(points))
    for d in HEMISPHERE:
        ray = t * d[0] + b * d[1] + normals * d[2]
        free = np.ones(len(points))
        for k, step in enumerate(AO_STEPS):
            blocked = occ.hit(start + ray * step)
            free = np.where(blocked, np.minimum(free, k / len(AO_STEPS)), free)
        open_ += free
    return open_ / len(HEMISPHERE)


def direct(
    occ: Occupancy, points: np.ndarray, normals: np.ndarray, light: Light, rng: np.random.Generator
) -> np.ndarray:
    """Irradiance (N,) from one light: Lambert term, soft falloff, soft shadow (rays to 3 points of
    the light, each sampled every few voxels; the last 35 cm before the light, its own shade, is
    skipped). Beyond three reaches, where a lamp adds little, its shadows are not traced."""
    to = light.position[None, :] - points
    dist = np.linalg.norm(to, axis=1) + 1e-6
    ldir = to / dist[:, None]
    lam = np.clip((normals * ldir).sum(axis=1), 0.0, 1.0) * 0.8 + 0.2
    value = lam / (1.0 + (dist / light.reach) ** 2)
    if light.facing is not None:
        value *= np.clip(-(ldir @ light.facing), 0.0, 1.0) ** 0.7
    traced = np.flatnonzero((dist < 3 * light.reach) | (light.facing is not None))
    lit = np.full(len(points), 3.0)
    lit[traced] = 0.0
    start = points[traced] + normals[traced] * (VOXEL * 2.2)
    for _ in range(3):
        target = light.position + rng.normal(0, light.size, 3)
        seg = target[None, :] - start
        reach = np.clip(1.0 - 0.35 / (np.linalg.norm(seg, axis=1) + 1e-6), 0.0, 1.0)[:, None]
        blocked = np.zeros(len(traced), bool)
        for f in np.linspace(0.0, 1.0, 12):
            blocked |= occ.blocks(start + seg * (reach * f))
        lit[traced] += ~blocked
    return value * (0.25 + 0.75 * lit / 3)


def smooth_field(
    rng: np.random.Generator, points: np.ndarray, wavelength: float, terms: int = 4
) -> np.ndarray:
    """A smooth random field (about -1..1) over 3D space: a sum of random plane waves."""
    k = rng.normal(0, 1, (terms, 3))
    k = (
        k
        / np.linalg.norm(k, axis=1, keepdims=True)
        * 2
        * np.pi
        / (wavelength * rng.uniform(0.6, 1.4, (terms, 1)))
    )
    return np.sin(points @ k.T + rng.uniform(0, 2 * np.pi, terms)).sum(axis=1) / np.sqrt(terms / 2)


def blur(values: np.ndarray, faces: np.ndarray, passes: int) -> np.ndarray:
    """Fusion's colour blur: each pass averages every face's corners and gives every vertex the mean
    of its faces (a vertex without faces keeps its value)."""
    n = len(values)
    corners = faces.ravel()
    count = np.bincount(corners, minlength=n).astype(np.float64)
    out = values
    for _ in range(passes):
        face_mean = out[faces].mean(axis=1)
        spread = np.repeat(face_mean, 3, axis=0)
        summed = np.stack([np.bincount(corners, spread[:, c], n) for c in range(out.shape[1])], 1)
        out = np.where(count[:, None] > 0, summed / np.maximum(count, 1)[:, None], out)
    return out


def bake(
    points: np.ndarray,
    normals: np.ndarray,
    faces: np.ndarray,
    albedo: np.ndarray,
    instance: np.ndarray,
    lights: list[Light],
    rng: np.random.Generator,
) -> np.ndarray:
    """Vertex colours (N, 3) uint8 of the mesh under ``lights``, with the exposure drift and
    blotches a fused scan shows."""
    occ = Occupancy(points)
    # one lighting sample per small cell and normal direction
    axis = np.abs(normals).argmax(axis=1)
    side = np.take_along_axis(normals, axis[:, None], 1)[:, 0] > 0
    q = ((points - occ.origin) / CELL).astype(np.int64)
    key = ((q[:, 0] * 4096 + q[:, 1]) * 4096 + q[:, 2]) * 6 + axis * 2 + side
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    p, n = points[first].astype(np.float32), normals[first].astype(np.float32)
    ao = ambient_occlusion(occ, p, n)
    light = np.zeros((len(p), 3))
    for source in lights:
        light += direct(occ, p, n, source, rng)[:, None] * source.power[None, :]
    ambient = rng.uniform(0.25, 0.4)
    # fusion averages auto-exposed frames: the exposure drifts over the room and differs per object
    drift = np.exp(0.3 * smooth_field(rng, p, rng.uniform(1.5, 4.0)))[:, None]
    drift = drift * np.exp(
        0.05 * np.stack([smooth_field(rng, p, rng.uniform(0.8, 2.0)) for _ in range(3)], 1)
    )
    light = ((light + ambient * (0.25 + 0.75 * ao)[:, None]) * drift)[inverse]
    # blotches: neighbouring stretches fused from frames of different exposure (10-30 cm)
    blotch = np.exp(rng.uniform(0.06, 0.14) * smooth_field(rng, points, rng.uniform(0.1, 0.3), terms=8))
    exposure = np.exp(rng.normal(0, 0.1, int(instance.max()) + 1))[instance] * blotch
    # scans are warm on average (real: mean R/G 1.12, B/G 0.85), some neutral or cool
    white = np.exp(rng.normal(0.55, 0.6) * np.array([0.1, 0.0, -0.13]) + rng.normal(0, 0.025, 3))
    rgb = albedo * light * exposure[:, None] * white[None, :]
    # auto exposure and a soft shoulder (1 - exp(-2x)): the brightest 2 % reach 0.92-0.99, so
    # bright walls rarely clip (real scans: 0.5 % of the vertices hold a channel at 255)
    top = max(float(np.percentile(rgb.max(axis=1), 98)), 1e-6)
    rgb *= -np.log(1.0 - rng.uniform(0.92, 0.99) * (1.0 - np.exp(-2.0))) / (2.0 * top)
    rgb = (1.0 - np.exp(-2.0 * rgb)) / (1.0 - np.exp(-2.0))
    luma = rgb @ np.array([0.299, 0.587, 0.114])
    rgb = luma[:, None] + rng.uniform(0.7, 1.0) * (rgb - luma[:, None])
    rgb = blur(rgb, faces, 1)
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


def scene_lights(
    rng: np.random.Generator,
    size: np.ndarray,
    height: float,
    windows: list[tuple[np.ndarray, np.ndarray, float]],
    lamps: list[np.ndarray],
) -> list[Light]:
    """The room's lights: its windows (centre, inward normal, area), 0-3 ceiling lamps, its lamps."""
    daylight = rng.uniform(0.0, 1.0)  # from a dark evening to a bright afternoon
    sky = np.array([0.92, 0.97, 1.08])
    warm = np.array([1.1, 0.98, 0.82])
    out = [
        Light(c + n * 0.3, sky * daylight * (0.9 + 0.6 * area), 1.5 + area, n, 0.4) for c, n, area in windows
    ]
    n_ceiling = int(rng.integers(0 if windows else 1, 4))
    for _ in range(n_ceiling):
        pos = np.array([*(rng.uniform(0.2, 0.8, 2) * size), height - 0.15])
        out.append(Light(pos, warm * rng.uniform(0.5, 0.9), rng.uniform(1.8, 3.0), None, 0.3))
    for p in lamps:
        out.append(Light(p, warm * rng.uniform(0.25, 0.5), rng.uniform(0.8, 1.5), None, 0.1))
    return out
