"""Objects built from simple parts (boxes, cylinders, disks, wavy sheets), and their meshing.

An :class:`Item` is one annotated instance (or an unannotated prop) made of parts in its own frame:
x to the right, y to the front, z up from the floor. A :class:`Group` places items relative to
each other (a bed with its nightstands, a desk with its chair) and is placed in the room as one
footprint. Meshing applies what a hand-held scan cannot see: bottoms of low parts, tops of tall
ones and the backs of objects standing against a wall are left out. Real furniture is not made of
sharp boxes: a box part can be rounded (every vertex projected onto the box with rounded edges,
for upholstery and mattresses; boards get a few millimetres of bevel) and its top can sag where it
is sat or lain on, or bulge (pillows).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from jpseg.synth.appearance import Material, albedo
from jpseg.synth.meshing import Chunk, Surface, breakpoints, cylinder_side, disk, holes, plane, wavy

#: Parts whose top is above this height (m) are not scanned from above.
UNSEEN_TOP = 1.85
#: Parts whose bottom is below this height (m) are not scanned from below.
UNSEEN_BOTTOM = 1.0


@dataclass(frozen=True)
class Box:
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    material: Material
    skip: tuple[str, ...] = ()
    missing: float = 0.0  # holes per m^2 (glass that the sensor did not see)
    rounding: float = 0.0  # edge radius (m): upholstery and mattresses are round, boards bevelled
    sag: float = 0.0  # how far the top sinks in the middle (m); negative: it bulges (pillows)


@dataclass(frozen=True)
class Cylinder:
    centre: tuple[float, float]
    radius: float
    z0: float
    z1: float
    material: Material
    top: bool = True


@dataclass(frozen=True)
class Sheet:
    """A vertical sheet with folds in the plane y = ``y`` from x0 to x1, facing +y."""

    x0: float
    x1: float
    z0: float
    z1: float
    y: float
    amplitude: float
    wavelength: float
    material: Material


Part = Box | Cylinder | Sheet


@dataclass
class Item:
    """One object instance: raw category (a label-map key, None = unannotated), parts, and its pose
    (x, y, yaw) in the group frame."""

    raw: str | None
    parts: list[Part]
    pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hides_floor: bool = False

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """Local bounding box (lo, hi) of the parts."""
        los, his = [], []
        for p in self.parts:
            if isinstance(p, Box):
                los.append(p.lo)
                his.append(p.hi)
            elif isinstance(p, Cylinder):
                los.append((p.centre[0] - p.radius, p.centre[1] - p.radius, p.z0))
                his.append((p.centre[0] + p.radius, p.centre[1] + p.radius, p.z1))
            else:
                los.append((p.x0, p.y - p.amplitude, p.z0))
                his.append((p.x1, p.y + p.amplitude, p.z1))
        return np.min(los, axis=0), np.max(his, axis=0)


@dataclass
class Group:
    """Items placed together; ``half`` is the footprint half-size (x, y) around the group origin,
    whose back edge (y = -half[1]) goes against the wall when ``against_wall``."""

    items: list[Item]
    half: tuple[float, float]
    against_wall: bool = False
    clearance: float = 0.1
    name: str = ""
    hides_wall: bool = True

    @property
    def height(self) -> float:
        return float(max(it.extent()[1][2] for it in self.items))


def shifted(
    part: Part, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0, material: Material | None = None
) -> Part:
    """The part moved by (dx, dy, dz), optionally with another material."""
    m = material or part.material
    if isinstance(part, Box):
        lo, hi = part.lo, part.hi
        return replace(
            part, lo=(lo[0] + dx, lo[1] + dy, lo[2] + dz), hi=(hi[0] + dx, hi[1] + dy, hi[2] + dz), material=m
        )
    if isinstance(part, Cylinder):
        c = part.centre
        return replace(part, centre=(c[0] + dx, c[1] + dy), z0=part.z0 + dz, z1=part.z1 + dz, material=m)
    return replace(
        part, x0=part.x0 + dx, x1=part.x1 + dx, y=part.y + dy, z0=part.z0 + dz, z1=part.z1 + dz, material=m
    )


def shift_item(item: Item, dx: float = 0.0, dy: float = 0.0, dz: float = 0.0) -> Item:
    """The item with every part moved by (dx, dy, dz) in its own frame."""
    return replace(item, parts=[shifted(p, dx, dy, dz) for p in item.parts])


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose b expressed in the frame of pose a -> pose in a's parent frame."""
    c, s = np.cos(a[2]), np.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])


def rotation(yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


_FACES = {  # name -> (origin corner selector, eu axis, ev axis); normal = eu x ev points outwards
    "+x": ((1, 0, 0), (0, 1, 0), (0, 0, 1)),
    "-x": ((0, 1, 0), (0, -1, 0), (0, 0, 1)),
    "+y": ((1, 1, 0), (-1, 0, 0), (0, 0, 1)),
    "-y": ((0, 0, 0), (1, 0, 0), (0, 0, 1)),
    "+z": ((0, 0, 1), (1, 0, 0), (0, 1, 0)),
    "-z": ((0, 1, 0), (1, 0, 0), (0, -1, 0)),
}


def box_surfaces(part: Box, spacing: float, skip: set[str]) -> list[Surface]:
    lo, hi = np.asarray(part.lo, np.float64), np.asarray(part.hi, np.float64)
    size = hi - lo
    out = []
    for name, (corner, eu, ev) in _FACES.items():
        if name in skip or name in part.skip:
            continue
        eu_a, ev_a = np.asarray(eu, np.float64), np.asarray(ev, np.float64)
        lu, lv = float(np.abs(eu_a) @ size), float(np.abs(ev_a) @ size)
        if lu < 1e-4 or lv < 1e-4:
            continue
        origin = lo + np.asarray(corner) * size
        keep = None
        if part.missing > 0:
            keep = holes(
                np.random.default_rng([part.material.seed, len(out)]), lu, lv, part.missing, (0.1, 0.5)
            )
        s = plane(origin, eu_a, ev_a, breakpoints(lu, spacing), breakpoints(lv, spacing), keep)
        if s is not None:
            out.append(_soften(s, lo, hi, part.rounding, part.sag))
    return out


def _soften(surface: Surface, lo: np.ndarray, hi: np.ndarray, radius: float, sag: float) -> Surface:
    """Round the box's edges (each vertex projected onto the rounded box of ``radius``) and let
    its top sag. Both are functions of the position alone, so the faces' shared edges stay welded."""
    if radius <= 0 and sag == 0:
        return surface
    p = surface.points
    normals = surface.normals
    r = min(radius, 0.45 * float(np.min(hi - lo)))
    if r > 1e-4:
        q = np.clip(p, lo + r, hi - r)
        d = p - q
        length = np.linalg.norm(d, axis=1)
        edge = length > 1e-9
        normals = normals.copy()
        normals[edge] = d[edge] / length[edge, None]
        p = p.copy()
        p[edge] = q[edge] + r * normals[edge]
    if sag:
        half = np.maximum((hi - lo)[:2] / 2, 1e-6)
        x, y = ((p[:, :2] - (lo + hi)[:2] / 2) / half).T
        up = np.clip((p[:, 2] - lo[2]) / max(hi[2] - lo[2], 1e-6), 0.0, 1.0) ** 2
        p = p.copy()
        p[:, 2] -= sag * up * np.clip(1 - x * x, 0, 1) * np.clip(1 - y * y, 0, 1)
    surface.points, surface.normals = p, np.ascontiguousarray(normals)
    return surface


def part_surfaces(part: Part, spacing: float, against_wall_back: float | None) -> list[Surface]:
    """Surfaces of one part in its item frame, leaving out what a scan would not see."""
    if isinstance(part, Box):
        skip: set[str] = set()
        if part.lo[2] < UNSEEN_BOTTOM:
            skip.add("-z")
        if part.hi[2] > UNSEEN_TOP:
            skip.add("+z")
        if against_wall_back is not None and part.lo[1] <= against_wall_back + 0.03:
            skip.add("-y")
        return box_surfaces(part, spacing, skip)
    if isinstance(part, Cylinder):
        c = np.array([part.centre[0], part.centre[1], 0.0])
        out = [s for s in [cylinder_side(c, part.radius, part.z0, part.z1, spacing)] if s is not None]
        if part.top and part.z1 <= UNSEEN_TOP:
            out.append(disk(np.array([part.centre[0], part.centre[1], part.z1]), part.radius, spacing))
        return out
    origin = np.array([part.x1, part.y, part.z0])  # u runs along -x so that the normal faces +y
    us, vs = breakpoints(part.x1 - part.x0, spacing), breakpoints(part.z1 - part.z0, spacing)
    return [
        wavy(
            origin,
            np.array([-1.0, 0, 0]),
            np.array([0, 0, 1.0]),
            us,
            vs,
            part.amplitude,
            part.wavelength,
            0.0,
        )
    ]


def _transform(surface: Surface, pose: tuple[float, float, float]) -> Surface:
    r = rotation(pose[2])
    surface.points = surface.points @ r.T + np.array([pose[0], pose[1], 0.0])
    surface.normals = surface.normals @ r.T
    return surface


def mesh_item(
    item: Item,
    pose: tuple[float, float, float],
    spacing: float,
    instance: int,
    first_part: int,
    against_wall: bool,
) -> list[Chunk]:
    """Chunks of an item placed at ``pose`` (its world pose); parts numbered from ``first_part``."""
    back = float(item.extent()[0][1]) if against_wall else None
    chunks = []
    for k, part in enumerate(item.parts):
        for surface in part_surfaces(part, spacing, back):
            colour = albedo(part.material, surface.uv)
            glass = part.material.texture == "glass"
            chunks.append(Chunk(_transform(surface, pose), first_part + k, instance, colour, glass))
    return chunks
