"""Room layout: the floor plan (rectangular or L-shaped), walls with their doors and windows, and
the placement of furniture groups and wall items without overlaps.

Everything here is in the room's aligned frame: floor at z = 0, walls along the x and y axes, the
floor plan inside [0, W] x [0, D].
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from jpseg.synth.parts import Group, Item, shift_item


@dataclass
class Footprint:
    """An oriented rectangle on the floor: centre (x, y), half-size (hx, hy), yaw."""

    centre: np.ndarray
    half: np.ndarray
    yaw: float

    def corners(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * self.half
        return local @ np.array([[c, s], [-s, c]]) + self.centre

    def axes(self) -> np.ndarray:
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, s], [-s, c]])

    def inflated(self, margin: float) -> Footprint:
        return Footprint(self.centre, self.half + margin, self.yaw)

    def contains(self, xy: np.ndarray, shrink: float = 0.0) -> np.ndarray:
        """Which points (N, 2) lie inside the rectangle shrunk by ``shrink``."""
        local = (xy - self.centre) @ self.axes().T
        return (np.abs(local) < self.half - shrink).all(axis=1)


def overlaps(a: Footprint, b: Footprint) -> bool:
    """Separating-axis test for two oriented rectangles."""
    ca, cb = a.corners(), b.corners()
    for axis in np.concatenate([a.axes(), b.axes()]):
        pa, pb = ca @ axis, cb @ axis
        if pa.max() <= pb.min() or pb.max() <= pa.min():
            return False
    return True


@dataclass
class Opening:
    """A door or window in a wall: along-wall range t0..t1, heights z0..z1, recess depth."""

    kind: str
    t0: float
    t1: float
    z0: float
    z1: float
    depth: float


@dataclass
class Wall:
    """One straight wall from p0 to p1 (counter-clockwise around the floor), facing the room."""

    p0: np.ndarray
    p1: np.ndarray
    openings: list[Opening] = field(default_factory=list)
    occupied: list[tuple[float, float, float, float]] = field(default_factory=list)
    hidden: list[tuple[float, float, float, float]] = field(default_factory=list)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p0))

    @property
    def direction(self) -> np.ndarray:
        return (self.p1 - self.p0) / self.length

    @property
    def normal(self) -> np.ndarray:
        d = self.direction
        return np.array([-d[1], d[0]])

    @property
    def yaw(self) -> float:
        """Yaw that turns an object's +y (its front) to face away from this wall."""
        n = self.normal
        return float(np.arctan2(-n[0], n[1]))

    def point(self, t: float, offset: float = 0.0) -> np.ndarray:
        return self.p0 + self.direction * t + self.normal * offset

    def free(self, t0: float, t1: float, z0: float, z1: float, margin: float = 0.05) -> bool:
        """Whether the wall rectangle is clear of openings and occupied rectangles."""
        rects = [(o.t0, o.t1, o.z0, o.z1) for o in self.openings] + self.occupied
        return all(
            t1 + margin <= a or t0 - margin >= b or z1 + margin <= c or z0 - margin >= d
            for a, b, c, d in rects
        )


@dataclass
class Placed:
    """A group placed in the room at pose (x, y, yaw), against ``wall`` (index) or free."""

    group: Group
    pose: tuple[float, float, float]
    wall: int | None


@dataclass
class Room:
    """A room's plan and contents, in the aligned frame."""

    kind: str
    width: float
    depth: float
    height: float
    notch: tuple[float, float, float, float] | None
    walls: list[Wall]
    placed: list[Placed] = field(default_factory=list)
    wall_items: list[tuple[Item, tuple[float, float, float], int]] = field(default_factory=list)
    footprints: list[Footprint] = field(default_factory=list)

    @property
    def size(self) -> np.ndarray:
        return np.array([self.width, self.depth])

    def inside(self, fp: Footprint, margin: float = 0.02) -> bool:
        c = fp.corners()
        if (
            (c < margin).any()
            or (c[:, 0] > self.width - margin).any()
            or (c[:, 1] > self.depth - margin).any()
        ):
            return False
        return self.notch is None or not overlaps(fp, self.notch_footprint(margin))

    def notch_footprint(self, margin: float = 0.0) -> Footprint:
        x0, y0, x1, y1 = self.notch
        return Footprint(
            np.array([(x0 + x1) / 2, (y0 + y1) / 2]),
            np.array([(x1 - x0) / 2 + margin, (y1 - y0) / 2 + margin]),
            0.0,
        )

    def floor_contains(self, xy: np.ndarray) -> np.ndarray:
        """Which points lie on the floor (inside the bounding rectangle, outside the notch)."""
        inside = (xy[:, 0] >= 0) & (xy[:, 0] <= self.width) & (xy[:, 1] >= 0) & (xy[:, 1] <= self.depth)
        if self.notch is not None:
            x0, y0, x1, y1 = self.notch
            inside &= ~((xy[:, 0] > x0) & (xy[:, 0] < x1) & (xy[:, 1] > y0) & (xy[:, 1] < y1))
        return inside

    def fits(self, fp: Footprint, clearance: float) -> bool:
        return self.inside(fp) and not any(
            overlaps(fp.inflated(clearance), other) for other in self.footprints
        )

    # ------------------------------------------------------------------------------ placement

    def place_against_wall(
        self, group: Group, rng: np.random.Generator, tries: int = 30, walls: list[int] | None = None
    ) -> bool:
        """Put a group with its back to a random wall; False when no free spot was found."""
        hx, hy = group.half
        height = group.height
        candidates = (
            walls if walls is not None else [i for i, w in enumerate(self.walls) if w.length > 2 * hx + 0.1]
        )
        if not candidates:
            return False
        for _ in range(tries):
            wi = int(candidates[int(rng.integers(len(candidates)))])
            wall = self.walls[wi]
            if wall.length < 2 * hx + 0.1:
                continue
            t = float(rng.uniform(hx + 0.05, wall.length - hx - 0.05))
            gap = float(rng.uniform(0.01, 0.04))
            if not wall.free(t - hx, t + hx, 0.0, height, 0.1):
                continue
            centre = wall.point(t, hy + gap)
            fp = Footprint(centre, np.array([hx, hy]), wall.yaw)
            if not self.fits(fp, group.clearance):
                continue
            self._commit(group, (float(centre[0]), float(centre[1]), wall.yaw), wi, fp)
            wall.occupied.append((t - hx, t + hx, 0.0, height))
            if group.hides_wall:
                wall.hidden.append((t - hx + 0.08, t + hx - 0.08, 0.0, max(0.0, height - 0.15)))
            return True
        return False

    def place_free(
        self, group: Group, rng: np.random.Generator, tries: int = 40, free_yaw: bool = False
    ) -> bool:
        """Put a group in the open floor, axis-aligned (or at any yaw with ``free_yaw``)."""
        hx, hy = group.half
        for _ in range(tries):
            yaw = (
                float(rng.uniform(0, 2 * np.pi))
                if free_yaw
                else float(rng.integers(4)) * np.pi / 2 + rng.normal(0, 0.05)
            )
            c, s = abs(np.cos(yaw)), abs(np.sin(yaw))
            ex, ey = c * hx + s * hy + 0.03, s * hx + c * hy + 0.03
            if 2 * ex > self.width or 2 * ey > self.depth:
                continue
            centre = np.array([rng.uniform(ex, self.width - ex), rng.uniform(ey, self.depth - ey)])
            fp = Footprint(centre, np.array([hx, hy]), yaw)
            if self.fits(fp, group.clearance):
                self._commit(group, (float(centre[0]), float(centre[1]), yaw), None, fp)
                return True
        return False

    def _commit(
        self, group: Group, pose: tuple[float, float, float], wall: int | None, fp: Footprint
    ) -> None:
        self.placed.append(Placed(group, pose, wall))
        self.footprints.append(fp)

    def reserve(self, fp: Footprint) -> None:
        """Keep furniture out of a floor region (in front of doors, under curtains)."""
        self.footprints.append(fp)

    def place_on_wall(
        self,
        item: Item,
        rng: np.random.Generator,
        z_range: tuple[float, float],
        gap: float = 0.005,
        walls: list[int] | None = None,
        tries: int = 30,
        t_range: tuple[float, float] | None = None,
    ) -> int | None:
        """Hang an item (built from z = 0, facing +y) on a wall at a height in ``z_range`` (and an
        along-wall position in ``t_range``, if given); returns the wall index or None."""
        lo, hi = item.extent()
        hx = float(max(-lo[0], hi[0]))
        h = float(hi[2] - lo[2])
        candidates = walls if walls is not None else list(range(len(self.walls)))
        for _ in range(tries):
            wi = int(candidates[int(rng.integers(len(candidates)))])
            wall = self.walls[wi]
            if wall.length < 2 * hx + 0.2:
                continue
            t = float(rng.uniform(*t_range) if t_range else rng.uniform(hx + 0.1, wall.length - hx - 0.1))
            z = float(rng.uniform(*z_range))
            if t - hx < 0.0 or t + hx > wall.length:
                continue
            if z + h > self.height - 0.05 or not wall.free(t - hx, t + hx, z, z + h, 0.08):
                continue
            wall.occupied.append((t - hx, t + hx, z, z + h))
            p = wall.point(t, gap)
            self.wall_items.append((shift_item(item, dz=z), (float(p[0]), float(p[1]), wall.yaw), wi))
            return wi
        return None


def floor_plan(
    rng: np.random.Generator, width: float, depth: float, l_shaped: bool
) -> tuple[list[np.ndarray], tuple | None]:
    """Counter-clockwise floor polygon corners and the notch rectangle cut from an L-shaped plan."""
    if not l_shaped:
        corners = [np.array(p, np.float64) for p in ((0, 0), (width, 0), (width, depth), (0, depth))]
        return corners, None
    a, b = rng.uniform(0.3, 0.45) * width, rng.uniform(0.3, 0.45) * depth
    corner = int(rng.integers(4))
    # notch at the (+x, +y) corner, then mirrored to the chosen corner
    pts = np.array(
        [(0, 0), (width, 0), (width, depth - b), (width - a, depth - b), (width - a, depth), (0, depth)],
        np.float64,
    )
    notch = [width - a, depth - b, width, depth]
    if corner in (1, 2):
        pts[:, 0] = width - pts[:, 0]
        notch = [0.0, notch[1], a, notch[3]]
    if corner in (2, 3):
        pts[:, 1] = depth - pts[:, 1]
        notch = [notch[0], 0.0, notch[2], b]
    if corner in (1, 3):
        pts = pts[::-1]
    start = int(np.argmin(pts[:, 0] * 1e3 + pts[:, 1]))
    pts = np.roll(pts, -start, axis=0)
    return [p for p in pts], tuple(float(v) for v in notch)


def make_room(
    rng: np.random.Generator, kind: str, width: float, depth: float, height: float, l_shaped: bool
) -> Room:
    corners, notch = floor_plan(rng, width, depth, l_shaped)
    walls = [Wall(corners[i], corners[(i + 1) % len(corners)]) for i in range(len(corners))]
    return Room(kind, width, depth, height, notch, walls)
