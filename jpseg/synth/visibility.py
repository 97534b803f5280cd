"""What a scanner could have seen: faces that no ray from any plausible scanner position hits are
dropped, as a real reconstruction only holds surfaces the sensor saw (floor under furniture, wall
behind it, faces pressed against each other, insides of closed boxes).

Rays are cast with the one ray caster (:class:`jpseg.render.raycast.RayCaster`) from a grid over
the room's free floor at two hand-held heights, in directions spread over the sphere within the
tilts a scanner is held at, and through low-resolution pinhole views of the scan trajectory. The
rays are sparse (a few per face), so a face counts as seen when a front-facing hit lands in the
same small voxel of the same surface patch (or one of its six neighbours): visibility is decided per
few-centimetre piece of surface, which keeps the step cheap and leaves no pinholes in seen
surfaces.
"""

from __future__ import annotations

import numpy as np

from jpseg.render.cameras import DEFAULT_INTRINSIC, HEIGHT, WIDTH, scale_intrinsic
from jpseg.render.raycast import RayCaster, pinhole_rays
from jpseg.synth.layout import Room
from jpseg.synth.meshing import WeldedMesh

#: Spacing (m) of the scanner positions over the free floor, and their heights above it.
GRID_STEP = 0.6
HEIGHTS = (1.3, 1.9)
#: Rays from all scanner positions together (a room's cost does not grow with its size), the
#: fewest per position, and the largest tilt up or down (degrees).
GRID_RAYS = 100_000
MIN_DIRECTIONS = 1000
MAX_TILT = 60.0
#: Every how many trajectory frames a low-resolution view (width, height) is cast.
FRAME_STEP = 15
FRAME_SIZE = (32, 24)
#: Edge (m) of the voxels in which a hit makes a surface patch seen.
VOXEL = 0.07


def scanner_positions(room: Room) -> np.ndarray:
    """Positions (P, 3) on a grid over the free floor (outside every footprint) at :data:`HEIGHTS`."""
    xs = np.arange(GRID_STEP / 2, room.width, GRID_STEP)
    ys = np.arange(GRID_STEP / 2, room.depth, GRID_STEP)
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    grid = grid[room.floor_contains(grid)]
    free = np.ones(len(grid), dtype=bool)
    for fp in room.footprints:
        free &= ~fp.inflated(0.1).contains(grid)
    if free.any():
        grid = grid[free]
    return np.concatenate([np.column_stack([grid, np.full(len(grid), h)]) for h in HEIGHTS])


def _directions(count: int) -> np.ndarray:
    """Unit directions (D, 3) of a Fibonacci sphere of ``count`` points within :data:`MAX_TILT`."""
    i = np.arange(count) + 0.5
    z = 1.0 - 2.0 * i / count
    keep = np.abs(z) <= np.sin(np.radians(MAX_TILT))
    z, i = z[keep], i[keep]
    r = np.sqrt(1.0 - z**2)
    a = np.pi * (1.0 + 5**0.5) * i
    return np.column_stack([r * np.cos(a), r * np.sin(a), z])


def scan_rays(room: Room, poses: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Rays (R, 6) from the scanner positions (each turned by a random azimuth) and from every
    :data:`FRAME_STEP`-th valid trajectory pose (camera-to-world, the scan's depth camera)."""
    positions = scanner_positions(room)
    base = _directions(max(MIN_DIRECTIONS, GRID_RAYS // max(1, len(positions))))
    turn = rng.uniform(0.0, 2 * np.pi, len(positions))
    c, s = np.cos(turn), np.sin(turn)
    x = c[:, None] * base[:, 0] - s[:, None] * base[:, 1]
    y = s[:, None] * base[:, 0] + c[:, None] * base[:, 1]
    z = np.broadcast_to(base[:, 2], x.shape)
    origins = np.broadcast_to(positions[:, None], (*x.shape, 3))
    grid = np.concatenate([origins, np.stack([x, y, z], -1)], -1).reshape(-1, 6)
    frames = poses[np.isfinite(poses).all(axis=(1, 2))][::FRAME_STEP]
    if not len(frames):
        return grid.astype(np.float32)
    k = scale_intrinsic(DEFAULT_INTRINSIC, (WIDTH, HEIGHT), FRAME_SIZE)
    views = pinhole_rays(k, frames, *FRAME_SIZE).reshape(-1, 6)
    return np.concatenate([grid, views]).astype(np.float32)


def _keys(patch: np.ndarray, points: np.ndarray) -> np.ndarray:
    """One int64 per (patch, voxel of the point): 14 bits per voxel axis, offset to stay positive,
    so adding one of :data:`_NEIGHBOURS` moves a key to a neighbouring voxel."""
    c = np.floor(points / VOXEL).astype(np.int64) + (1 << 13)
    return (patch.astype(np.int64) << 42) | (c[:, 0] << 28) | (c[:, 1] << 14) | c[:, 2]


#: Key differences from a voxel to itself and its six face neighbours.
_NEIGHBOURS = np.array([0, 1 << 28, -(1 << 28), 1 << 14, -(1 << 14), 1, -1], dtype=np.int64)


def seen_faces(mesh: WeldedMesh, rays: np.ndarray) -> np.ndarray:
    """Mask of the faces seen by ``rays``: hit from the front, or on a patch with a front-facing hit
    in the voxel of the face centre or a face-neighbouring one."""
    caster = RayCaster(mesh.vertices, mesh.faces)
    hits = caster.cast_rays(rays)
    front = hits.hit & (np.einsum("rc,rc->r", hits.normal, rays[:, 3:]) < 0)
    tri = hits.triangle[front]
    seen = np.zeros(len(mesh.faces), dtype=bool)
    seen[tri] = True
    points = rays[front, :3] + hits.depth[front, None] * rays[front, 3:]
    hit_keys = np.unique(_keys(mesh.face_patch[tri], points))
    hit_keys = np.sort((hit_keys[:, None] + _NEIGHBOURS[None]).ravel())
    v, f = mesh.vertices, mesh.faces
    keys = _keys(mesh.face_patch, (v[f[:, 0]] + v[f[:, 1]] + v[f[:, 2]]) / 3)
    pos = np.minimum(np.searchsorted(hit_keys, keys), len(hit_keys) - 1)
    return seen | (hit_keys[pos] == keys)


def cull_unseen(mesh: WeldedMesh, room: Room, poses: np.ndarray, rng: np.random.Generator) -> WeldedMesh:
    """The mesh without the faces no scanner ray sees and the vertices only they used; ``poses`` is
    the scan trajectory (room frame)."""
    return mesh.subset(seen_faces(mesh, scan_rays(room, poses, rng)))
