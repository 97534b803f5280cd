"""The camera path of a simulated hand-held scan (what ScanNet's "SfM poses" are).

The operator walks a smooth loop through the free floor at 1.2-1.8 m, crouching now and then,
looking in turn at the walls and furniture beside the path (scanned from 1-2 m) and across the
room, sweeping left and right and up and down, tilted down on the whole; a few frames lose
tracking (their pose is -inf, as in ScanNet). Poses are camera-to-world in the room's aligned
frame, OpenCV axes (x right, y down, z forward).
"""

from __future__ import annotations

import numpy as np

from jpseg.synth.layout import Footprint, Room

#: Distance walked between two frames (m).
STEP = 0.02


def look_rotation(forward: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Camera-to-world rotations (K, 3, 3) looking along ``forward`` (K, 3) with z up, rolled."""
    f = forward / np.linalg.norm(forward, axis=1, keepdims=True)
    right = np.cross(f, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right, axis=1, keepdims=True)
    down = np.cross(f, right)
    c, s = np.cos(roll)[:, None], np.sin(roll)[:, None]
    right, down = c * right + s * down, -s * right + c * down
    return np.stack([right, down, f], axis=2)


def _waypoints(room: Room, obstacles: list[Footprint], rng: np.random.Generator) -> np.ndarray:
    step = 0.25
    xs = np.arange(0.7, room.width - 0.7 + 1e-9, step)
    ys = np.arange(0.7, room.depth - 0.7 + 1e-9, step)
    if not len(xs) or not len(ys):
        xs, ys = np.array([room.width / 2]), np.array([room.depth / 2])
    grid = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2)
    inside = room.floor_contains(grid)
    if room.notch is not None:
        inside &= ~room.notch_footprint(0.5).contains(grid)
    free = inside.copy()
    for fp in obstacles:
        free &= ~fp.inflated(0.15).contains(grid)
    cand = grid[free] if free.sum() >= 4 else grid[inside] if inside.sum() >= 1 else grid
    n = int(np.clip(round(room.width * room.depth / 4.0), 3, 8))
    chosen = [int(rng.integers(len(cand)))]
    dist = np.linalg.norm(cand - cand[chosen[0]], axis=1)
    for _ in range(min(n, len(cand)) - 1):
        chosen.append(int(np.argmax(dist)))
        dist = np.minimum(dist, np.linalg.norm(cand - cand[chosen[-1]], axis=1))
    pts = cand[chosen] + rng.normal(0, 0.05, (len(chosen), 2))
    centre = pts.mean(axis=0)
    ang = np.arctan2(pts[:, 1] - centre[1], pts[:, 0] - centre[0])
    return pts[np.argsort(ang)]


def _loop(points: np.ndarray, count: int) -> np.ndarray:
    """A closed Catmull-Rom spline through ``points`` sampled at ``count`` positions."""
    n = len(points)
    if n == 1:
        return np.repeat(points, count, axis=0)
    t = np.linspace(0, n, count, endpoint=False)
    i = np.floor(t).astype(int)
    u = (t - i)[:, None]
    p0, p1, p2, p3 = (points[(i + k) % n] for k in (-1, 0, 1, 2))
    return 0.5 * (
        2 * p1 + (-p0 + p2) * u + (2 * p0 - 5 * p1 + 4 * p2 - p3) * u**2 + (-p0 + 3 * p1 - 3 * p2 + p3) * u**3
    )


def scan_trajectory(
    room: Room, obstacles: list[Footprint], rng: np.random.Generator, frames: int | None = None
) -> np.ndarray:
    """Camera-to-world poses (K, 4, 4) of one scan; lost-tracking frames are all -inf."""
    way = _waypoints(room, obstacles, rng)
    dense = _loop(way, 2000)
    length = float(np.linalg.norm(np.diff(np.concatenate([dense, dense[:1]]), axis=0), axis=1).sum())
    count = frames if frames is not None else int(np.clip(length / STEP, 200, 1500))
    xy = _loop(way, count)
    if room.notch is not None:
        nfp = room.notch_footprint(0.3)
        bad = nfp.contains(xy)
        if bad.any():
            local = xy[bad] - nfp.centre
            push = np.where(np.abs(local[:, 0]) / nfp.half[0] > np.abs(local[:, 1]) / nfp.half[1], 0, 1)
            local[np.arange(len(local)), push] = (
                np.sign(local[np.arange(len(local)), push]) * nfp.half[push] * 1.01
            )
            xy[bad] = local + nfp.centre
    s = np.linspace(0, 2 * np.pi, count, endpoint=False)

    def wobble(amplitude: float, cycles: tuple[float, float]) -> np.ndarray:
        f = rng.uniform(*cycles, 2)
        ph = rng.uniform(0, 2 * np.pi, 2)
        return amplitude * (0.6 * np.sin(f[0] * s + ph[0]) + 0.4 * np.sin(f[1] * s + ph[1]))

    # at 1.2-1.8 m, crouching now and then (to see under tables and into shelves)
    crouch = np.maximum(wobble(0.9, (1, 4)) - 0.45, 0.0)
    height = rng.uniform(1.35, 1.65) + wobble(0.15, (2, 7)) - crouch
    centre = np.array([room.width / 2, room.depth / 2])
    inward = np.arctan2(centre[1] - xy[:, 1], centre[0] - xy[:, 0])
    # in turn towards the walls and furniture beside the path (scanned from 1-2 m) and across the room
    facing = np.pi / 2 * (1 + np.cos(2 * s + rng.uniform(0, 2 * np.pi)))
    yaw = np.unwrap(inward) + facing + wobble(np.radians(rng.uniform(45, 75)), (3, 11))
    pitch = -np.radians(rng.uniform(8, 24)) + wobble(np.radians(24), (4, 13))
    roll = rng.normal(0, np.radians(1.5), count)
    forward = np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), np.sin(pitch)], 1)
    poses = np.tile(np.eye(4), (count, 1, 1))
    poses[:, :3, :3] = look_rotation(forward, roll)
    poses[:, :2, 3] = xy + rng.normal(0, 0.004, xy.shape)
    poses[:, 2, 3] = np.clip(height, 0.8, 1.8)
    for _ in range(int(rng.integers(0, 3))):  # lost tracking: short runs, never the first frame
        run = min(int(rng.integers(3, 25)), count // 20)
        start = int(rng.integers(1, count))
        poses[start : start + run] = -np.inf
    return poses
