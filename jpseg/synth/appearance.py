"""Surface materials: procedural textures evaluated per vertex at the mesh's own resolution.

Real scans carry the look of real materials, washed out by fusion: wood with grain and knots,
off-white, beige or grey paint with faint mottling, woven fabrics, carpets, tiles with grout and
grime, printed pictures. A material turns per-vertex (u, v) coordinates (metres in the surface
plane) into an albedo in 0..1; every texture adds value noise at a few centimetres (the detail a
2-3 cm mesh can hold) and a faint large-scale stain. Lighting is baked later (``lighting``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TEXTURES = (
    "plain",
    "grain",
    "stripes",
    "checks",
    "print",
    "tiles",
    "books",
    "glass",
    "panels",
    "fabric",
    "carpet",
)


@dataclass(frozen=True)
class Material:
    """A base colour (RGB 0..1), a texture kind, its scale in metres, an accent colour and a seed
    for the texture's random pattern."""

    color: tuple[float, float, float]
    texture: str = "plain"
    scale: float = 0.5
    accent: tuple[float, float, float] = (0.0, 0.0, 0.0)
    seed: int = 0


def value_noise(seed: int, u: np.ndarray, v: np.ndarray, cell: float) -> np.ndarray:
    """Smooth value noise in -1..1 on a lattice of ``cell`` metres (bilinear, hashed corners)."""
    x, y = u / cell, v / cell
    fi, fj = np.floor(x), np.floor(y)
    fx, fy = x - fi, y - fj
    fx, fy = fx * fx * (3 - 2 * fx), fy * fy * (3 - 2 * fy)
    i, j = fi.astype(np.int64), fj.astype(np.int64)
    salt = (seed * 2654435761) & 0xFFFFFFFF

    def corner(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        h = (a * 374761393 + b * 668265263 + salt) & 0xFFFFFFFF  # an integer hash of the lattice point
        h = ((h ^ (h >> 13)) * 1274126177) & 0xFFFFFFFF
        return (h ^ (h >> 16)) * (2.0 / 0xFFFFFFFF) - 1.0

    top = corner(i, j) * (1 - fx) + corner(i + 1, j) * fx
    bottom = corner(i, j + 1) * (1 - fx) + corner(i + 1, j + 1) * fx
    return top * (1 - fy) + bottom * fy


def albedo(material: Material, uv: np.ndarray) -> np.ndarray:
    """Per-vertex albedo (N, 3) in 0..1 of ``material`` at surface coordinates ``uv`` (N, 2)."""
    u, v = uv[:, 0], uv[:, 1]
    out = _pattern(material, u, v)
    seed = material.seed
    fine = 0.035 * value_noise(seed, u, v, 0.03)
    stain = 0.06 * value_noise(seed + 2, u, v, 0.7)
    return np.clip(out * (1.0 + fine + stain)[:, None], 0.0, 1.0)


def _pattern(material: Material, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    base = np.asarray(material.color, np.float64)
    accent = np.asarray(material.accent, np.float64)
    rng = np.random.default_rng(material.seed)
    s = max(material.scale, 1e-3)
    seed = material.seed
    kind = material.texture
    if kind == "plain":
        t = 0.04 * value_noise(seed + 3, u, v, s * 0.5)
        return base[None, :] * (1.0 + t[:, None])
    if kind == "grain":
        # rings across v, bent by noise; planks of slightly different tone; dark knots
        warp = 0.5 * value_noise(seed + 4, u * 0.3, v, 0.25)
        rings = np.sin(
            2 * np.pi * (v + 0.02 * warp * 10) / (s * 0.12) + 3 * value_noise(seed + 5, u * 0.2, v, 0.4)
        )
        plank = value_noise(seed + 6, np.floor(v / max(s * 0.6, 0.08)), 0 * u, 1.0)
        t = 0.07 * rings + 0.08 * plank + 0.04 * value_noise(seed + 7, u * 0.15, v * 3, 0.02)
        return base[None, :] * (1.0 + t[:, None])
    if kind == "fabric":
        weave = 0.05 * np.sin(u * 2 * np.pi / 0.006) * np.sin(v * 2 * np.pi / 0.006)
        t = weave + 0.06 * value_noise(seed + 8, u, v, 0.15)
        return base[None, :] * (1.0 + t[:, None])
    if kind == "carpet":
        t = 0.1 * value_noise(seed + 9, u, v, 0.015) + 0.05 * value_noise(seed + 10, u, v, 0.3)
        return base[None, :] * (1.0 + t[:, None])
    if kind == "stripes":
        m = 0.5 + 0.5 * np.tanh(6 * (np.sin(2 * np.pi * u / s + rng.uniform(0, 6.3)) - 0.3))
        return _mix(base, accent, m)
    if kind == "checks":
        m = ((np.floor(u / s) + np.floor(v / s)) % 2).astype(np.float64)
        return _mix(base, accent, 0.6 * m)
    if kind == "tiles":
        fu, fv = (u / s) % 1.0, (v / s) % 1.0
        grout = ((fu < 0.04) | (fv < 0.04)).astype(np.float64)
        tile_tone = 0.06 * value_noise(seed + 11, np.floor(u / s), np.floor(v / s), 1.0)
        grime = np.clip(value_noise(seed + 12, u, v, 0.25), 0, 1) * 0.15
        out = _mix(base, accent, np.clip(grout + grime * 0.5, 0, 1))
        return out * (1.0 + tile_tone - grime)[:, None]
    if kind == "panels":
        fu = (u / s) % 1.0
        gap = ((fu < 0.02) | (fu > 0.98)).astype(np.float64)
        return _mix(base, base * 0.45, gap)
    if kind == "books":
        width = rng.uniform(0.02, 0.05)
        slot = np.floor(u / width).astype(np.int64)
        colours = 0.55 * rng.uniform(0.1, 0.9, size=(256, 3)) + 0.45 * rng.uniform(0.2, 0.7, size=(256, 1))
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
        tone = 0.55 * rng.uniform(0.0, 1.0, 3) + 0.45 * rng.uniform(0.2, 0.8)  # prints fuse muted
        out = out * (1 - w[:, None]) + tone[None, :] * w[:, None]
    band = (np.sin(2 * np.pi * (u + 0.5 * v) / (size * rng.uniform(0.2, 0.6))) > 0.6).astype(np.float64)
    return out * (1 - 0.3 * band[:, None]) + 0.3 * band[:, None] * rng.uniform(0, 1, 3)[None, :]


def jitter_color(
    rng: np.random.Generator, rgb: tuple[float, float, float], amount: float = 0.06
) -> tuple[float, float, float]:
    """A base colour varied a little per object."""
    c = np.clip(np.asarray(rgb) * (1 + rng.normal(0, amount, 3)), 0.02, 0.98)
    return (float(c[0]), float(c[1]), float(c[2]))
