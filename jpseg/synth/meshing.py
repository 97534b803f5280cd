"""Meshing primitives: regular triangle grids on planes, cylinders and wavy sheets, and the
accumulator that welds them into one scene mesh.

Every surface is a (u, v) grid whose lines are spaced at most ``spacing`` apart, so triangle edges
have the density of ScanNet's ``vh_clean_2`` meshes. A surface carries per-vertex positions,
normals and (u, v) coordinates in metres (for textures).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

FaceMask = Callable[[np.ndarray], np.ndarray]
"""Maps face-centre (u, v) coordinates (M, 2) to a boolean keep mask (M,)."""


@dataclass
class Surface:
    """One meshed grid: vertices (N, 3), normals (N, 3), uv (N, 2) metres and faces (F, 3)."""

    points: np.ndarray
    normals: np.ndarray
    uv: np.ndarray
    faces: np.ndarray


def breakpoints(length: float, spacing: float, cuts: tuple[float, ...] | list[float] = ()) -> np.ndarray:
    """Grid coordinates from 0 to ``length`` that include every cut strictly inside, each interval
    split evenly into pieces no longer than ``spacing``."""
    marks = np.unique(np.clip(np.asarray([0.0, length, *cuts], dtype=np.float64), 0.0, length))
    marks = marks[np.concatenate([[True], np.diff(marks) > 1e-4])]
    marks[-1] = length
    pieces = [
        np.linspace(a, b, max(1, int(np.ceil((b - a) / spacing - 1e-6))) + 1)[:-1]
        for a, b in zip(marks[:-1], marks[1:], strict=True)
    ]
    return np.concatenate([*pieces, [length]]) if pieces else np.array([0.0, length])


def _grid(
    us: np.ndarray, vs: np.ndarray, flip: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vertex (u, v) (N, 2), faces (F, 2-triangles per cell), face-centre uv, vertex grid indices."""
    nu, nv = len(us), len(vs)
    iu, iv = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    uv = np.stack([us[iu.ravel()], vs[iv.ravel()]], axis=1)
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    if flip:
        faces = np.concatenate([np.stack([a, c, b], 1), np.stack([a, d, c], 1)])
    else:
        faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    centres = (uv[faces[:, 0]] + uv[faces[:, 1]] + uv[faces[:, 2]]) / 3.0
    return uv, faces, centres, np.stack([iu.ravel(), iv.ravel()], 1)


def used_vertices(faces: np.ndarray, num_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """Mask of the vertices the faces use, and the new index of every vertex once the unused ones
    are dropped (meaningful only where used)."""
    used = np.zeros(num_vertices, dtype=bool)
    used[faces.ravel()] = True
    return used, np.cumsum(used) - 1


def _compact(surface: Surface, keep: np.ndarray) -> Surface | None:
    """Drop the faces not kept and the vertices no face uses; None when nothing is left."""
    faces = surface.faces[keep]
    if not len(faces):
        return None
    used, remap = used_vertices(faces, len(surface.points))
    return Surface(
        surface.points[used],
        surface.normals[used],
        surface.uv[used],
        remap[faces],
    )


def holes(
    rng: np.random.Generator, lu: float, lv: float, rate: float, radius: tuple[float, float] = (0.04, 0.2)
) -> FaceMask:
    """A keep mask with ragged holes (missing scan data: ellipses with a wobbling rim), ``rate`` per
    m^2 on average, in a surface of size lu x lv."""
    n = int(rng.poisson(rate * lu * lv))
    centres = rng.uniform(0, 1, (n, 2)) * [lu, lv]
    radii = rng.uniform(*radius, (n, 2))
    wobble = rng.uniform(0, 2 * np.pi, (n, 2))

    def keep(uv: np.ndarray) -> np.ndarray:
        ok = np.ones(len(uv), bool)
        for c, r, ph in zip(centres, radii, wobble, strict=True):
            near = np.flatnonzero(
                (np.abs(uv[:, 0] - c[0]) < 1.6 * r[0]) & (np.abs(uv[:, 1] - c[1]) < 1.6 * r[1])
            )
            dn = (uv[near] - c) / r
            angle = np.arctan2(dn[:, 1], dn[:, 0])
            rim = 1.0 + 0.25 * np.sin(3 * angle + ph[0]) + 0.15 * np.sin(5 * angle + ph[1])
            ok[near[(dn**2).sum(axis=1) < rim**2]] = False
        return ok

    return keep


def plane(
    origin: np.ndarray,
    eu: np.ndarray,
    ev: np.ndarray,
    us: np.ndarray,
    vs: np.ndarray,
    keep: FaceMask | None = None,
    flip: bool = False,
) -> Surface | None:
    """A planar grid ``origin + u*eu + v*ev`` over the coordinates ``us`` x ``vs``.

    The normal is ``eu x ev`` (or its opposite with ``flip``); ``keep`` removes faces (openings,
    holes, hidden regions). Returns None when every face is removed.
    """
    uv, faces, centres, _ = _grid(us, vs, flip)
    points = origin[None, :] + uv[:, :1] * eu[None, :] + uv[:, 1:] * ev[None, :]
    normal = np.cross(eu, ev) * (-1.0 if flip else 1.0)
    normals = np.broadcast_to(normal / np.linalg.norm(normal), points.shape)
    surface = Surface(points, normals, uv, faces)
    mask = np.ones(len(faces), bool) if keep is None else keep(centres)
    return _compact(surface, mask) if not mask.all() else surface


def cylinder_side(
    centre: np.ndarray, radius: float, z0: float, z1: float, spacing: float, keep: FaceMask | None = None
) -> Surface | None:
    """The side of a vertical cylinder, normals pointing out; u runs along the circumference."""
    circumference = 2 * np.pi * radius
    n = max(8, int(np.ceil(circumference / spacing)))
    us = np.linspace(0.0, circumference, n + 1)
    vs = breakpoints(z1 - z0, spacing)
    uv, faces, centres, grid_idx = _grid(us, vs, flip=False)
    angle = uv[:, 0] / radius
    radial = np.stack([np.cos(angle), np.sin(angle), np.zeros_like(angle)], 1)
    points = centre[None, :] + radius * radial + np.stack([0 * angle, 0 * angle, z0 + uv[:, 1]], 1)
    # weld the seam: the last column of vertices is the first one
    seam = grid_idx[:, 0] == n
    remap = np.arange(len(points))
    remap[seam] = grid_idx[seam, 1]
    faces = remap[faces]
    surface = Surface(points, radial, uv, faces)
    mask = np.ones(len(faces), bool) if keep is None else keep(centres)
    return _compact(surface, mask)


def disk(centre: np.ndarray, radius: float, spacing: float, up: bool = True) -> Surface:
    """A horizontal disk of concentric rings (normal +z, or -z when ``up`` is False)."""
    rings = max(1, int(np.ceil(radius / spacing)))
    n = max(8, int(np.ceil(2 * np.pi * radius / spacing)))
    r = np.linspace(0.0, radius, rings + 1)[1:]
    ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    rr, aa = np.meshgrid(r, ang, indexing="ij")
    ring_pts = np.stack([rr.ravel() * np.cos(aa.ravel()), rr.ravel() * np.sin(aa.ravel())], 1)
    uv = np.concatenate([[[0.0, 0.0]], ring_pts])
    points = np.concatenate([centre[None, :2] + uv, np.full((len(uv), 1), centre[2])], 1)
    idx = 1 + np.arange(rings * n).reshape(rings, n)
    nxt = np.roll(idx, -1, axis=1)
    fan = np.stack([np.zeros(n, np.int64), idx[0], nxt[0]], 1)
    a, b, c, d = idx[:-1].ravel(), idx[1:].ravel(), nxt[1:].ravel(), nxt[:-1].ravel()
    faces = np.concatenate([fan, np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    if not up:
        faces = faces[:, ::-1]
    normals = np.broadcast_to(np.array([0.0, 0.0, 1.0 if up else -1.0]), points.shape)
    return Surface(points, normals, uv + radius, np.ascontiguousarray(faces))


def wavy(
    origin: np.ndarray,
    eu: np.ndarray,
    ev: np.ndarray,
    us: np.ndarray,
    vs: np.ndarray,
    amplitude: float,
    wavelength: float,
    phase: float,
) -> Surface:
    """A vertical sheet with folds: ``plane`` displaced along its normal by a sine of u."""
    surface = plane(origin, eu, ev, us, vs)
    normal = surface.normals[0].copy()
    k = 2 * np.pi / wavelength
    u = surface.uv[:, 0]
    offset = amplitude * np.sin(k * u + phase)
    slope = amplitude * k * np.cos(k * u + phase)
    eu_n = eu / np.linalg.norm(eu)
    normals = normal[None, :] - slope[:, None] * eu_n[None, :]
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    surface.points = surface.points + offset[:, None] * normal[None, :]
    surface.normals = normals
    return surface


@dataclass
class Chunk:
    """A surface placed in the scene with its part, instance and per-vertex albedo (N, 3) in 0..1;
    ``glass`` for glass and mirrors (the sensor gets no depth from them)."""

    surface: Surface
    part: int
    instance: int
    albedo: np.ndarray
    glass: bool = False


@dataclass
class WeldedMesh:
    """The scene mesh after welding: per-vertex arrays and faces."""

    vertices: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    instance: np.ndarray
    faces: np.ndarray
    glass: np.ndarray


def weld(chunks: list[Chunk], tolerance: float = 2e-4) -> WeldedMesh:
    """Concatenate chunks and merge coincident vertices of the same part (shared box edges).

    Vertices are ordered by part, then spatially within a part. Degenerate faces (two corners
    merged) are dropped.
    """
    sizes = np.array([len(c.surface.points) for c in chunks])
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    points = np.concatenate([c.surface.points for c in chunks])
    normals = np.concatenate([c.surface.normals for c in chunks])
    albedo = np.concatenate([c.albedo for c in chunks])
    part = np.repeat([c.part for c in chunks], sizes)
    instance = np.repeat([c.instance for c in chunks], sizes)
    glass = np.repeat([c.glass for c in chunks], sizes)
    faces = np.concatenate([c.surface.faces + s for c, s in zip(chunks, starts, strict=True)])
    q = np.round((points - points.min(axis=0)) / tolerance).astype(np.int64)
    if q.max() >= 1 << 16:
        raise ValueError("scene too large to weld at this tolerance")
    key = (part.astype(np.int64) << 48) | (q[:, 0] << 32) | (q[:, 1] << 16) | q[:, 2]
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    faces = inverse[faces]
    good = (faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])
    return WeldedMesh(
        points[first],
        normals[first],
        albedo[first],
        instance[first],
        faces[good].astype(np.int32),
        glass[first],
    )
