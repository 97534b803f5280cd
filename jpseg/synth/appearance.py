"""Surface colours: materials with procedural textures, and the scene lighting applied to them.

A material turns per-vertex (u, v) coordinates (metres in the surface plane) into an albedo in
0..1; lighting then shades the albedo by the vertex normal and the distance to the room's lights,
and adds sensor noise, so the vertex colours look like a fused RGB-D scan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TEXTURES = ("plain", "grain", "stripes", "checks", "print", "tiles", "books", "glass", "panels")


@dataclass(frozen=True)
class Material:
    """A base colour (RGB 0..1), a texture kind, its scale in metres, an accent colour and a seed
    for the texture's random pattern."""

    color: tuple[float, float, float]
    texture: str = "plain"
    scale: float = 0.5
    accent: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0


def albedo(material: Material, uv: np.ndarray) -> np.ndarray:
    """Per-vertex albedo (N, 3) in 0..1 of ``material`` at surface coordinates ``uv`` (N, 2)."""
    base = np.asarray(material.color, np.float64)
    accent = np.asarray(material.accent, np.float64)
    u, v = uv[:, 0], uv[:, 1]
    rng = np.random.default_rng(material.seed)
    s = max(material.scale, 1e-3)
    kind = material.texture
    if kind == "plain":
        ph = rng.uniform(0, 2 * np.pi, 2)
        t = 0.04 * np.sin(u / s * 2.1 + ph[0]) * np.sin(v / s * 1.7 + ph[1])
        return base[None, :] * (1.0 + t[:, None])
    if kind == "grain":
        ph = rng.uniform(0, 2 * np.pi)
        t = 0.08 * np.sin(2 * np.pi * v / s + 2.5 * np.sin(u * 3.0 + ph)) + 0.03 * np.sin(u * 40.0 + ph)
        return base[None, :] * (1.0 + t[:, None])
    if kind == "stripes":
        m = (np.sin(2 * np.pi * u / s + rng.uniform(0, 6.3)) > 0.3).astype(np.float64)
        return _mix(base, accent, m)
    if kind == "checks":
        m = ((np.floor(u / s) + np.floor(v / s)) % 2).astype(np.float64)
        return _mix(base, accent, m)
    if kind == "tiles":
        fu, fv = (u / s) % 1.0, (v / s) % 1.0
        grout = ((fu < 0.05) | (fv < 0.05)).astype(np.float64)
        return _mix(base, accent, grout)
    if kind == "panels":
        fu = (u / s) % 1.0
        gap = ((fu < 0.02) | (fu > 0.98)).astype(np.float64)
        return _mix(base, base * 0.35, gap)
    if kind == "books":
        width = rng.uniform(0.02, 0.05)
        slot = np.floor(u / width).astype(np.int64)
        colours = rng.uniform(0.1, 0.9, size=(256, 3))
        return colours[slot % 256] * (0.85 + 0.15 * (v / max(v.max(initial=0.0), 1e-6)))[:, None]
    if kind == "print":
        return _print(rng, base, u, v, s)
    if kind == "glass":
        t = np.clip(v / max(s, 1e-3), 0.0, 1.0)
        return _mix(base, accent, t)
    raise ValueError(f"unknown texture {kind!r}")


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a[None, :] * (1.0 - t[:, None]) + b[None, :] * t[:, None]


def _print(
    rng: np.random.Generator, base: np.ndarray, u: np.ndarray, v: np.ndarray, size: float
) -> np.ndarray:
    """A picture's print: a background colour and a few soft coloured blobs and bands."""
    out = np.broadcast_to(base, (len(u), 3)).copy()
    for _ in range(int(rng.integers(3, 8))):
        cu, cv = rng.uniform(0, size, 2)
        r = rng.uniform(0.05, 0.35) * size
        w = np.exp(-((u - cu) ** 2 + (v - cv) ** 2) / (2 * r * r))
        out = out * (1 - w[:, None]) + rng.uniform(0.0, 1.0, 3)[None, :] * w[:, None]
    band = (np.sin(2 * np.pi * (u + 0.5 * v) / (size * rng.uniform(0.2, 0.6))) > 0.6).astype(np.float64)
    return out * (1 - 0.3 * band[:, None]) + 0.3 * band[:, None] * rng.uniform(0, 1, 3)[None, :]


@dataclass(frozen=True)
class Lighting:
    """Room lighting: a key direction, point lights (x, y, z) and their reach, ambient level."""

    direction: np.ndarray
    lights: np.ndarray
    reach: float
    ambient: float
    noise: float


def shade(lighting: Lighting, points: np.ndarray, normals: np.ndarray, albedo_rgb: np.ndarray,
          rng: np.random.Generator) -> np.ndarray:  # fmt: skip
    """Vertex colours (N, 3) uint8: albedo under the lighting, with per-vertex sensor noise."""
    lam = np.clip(normals @ lighting.direction, 0.0, 1.0)
    d2 = ((points[:, None, :] - lighting.lights[None, :, :]) ** 2).sum(-1).min(axis=1)
    falloff = 1.0 / (1.0 + d2 / lighting.reach**2)
    light = lighting.ambient + 0.25 * lam + 0.45 * falloff
    rgb = albedo_rgb * light[:, None] * 1.15
    rgb = rgb + rng.normal(0.0, lighting.noise, size=rgb.shape)
    return np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint8)


def random_lighting(rng: np.random.Generator, size: np.ndarray, height: float) -> Lighting:
    """Lighting for a room of extent ``size`` (x, y): 1-3 ceiling lights and a slanted key light."""
    n = int(rng.integers(1, 4))
    lights = np.stack([rng.uniform(0.2, 0.8, n) * size[0], rng.uniform(0.2, 0.8, n) * size[1],
                       np.full(n, height - 0.1)], 1)  # fmt: skip
    az = rng.uniform(0, 2 * np.pi)
    direction = np.array([np.cos(az) * 0.6, np.sin(az) * 0.6, 0.8])
    return Lighting(direction / np.linalg.norm(direction), lights, float(rng.uniform(1.5, 3.0)),
                    float(rng.uniform(0.45, 0.6)), float(rng.uniform(0.012, 0.025)))  # fmt: skip


def jitter_color(
    rng: np.random.Generator, rgb: tuple[float, float, float], amount: float = 0.06
) -> tuple[float, float, float]:
    """A base colour varied a little per object."""
    c = np.clip(np.asarray(rgb) * (1 + rng.normal(0, amount, 3)), 0.02, 0.98)
    return (float(c[0]), float(c[1]), float(c[2]))
