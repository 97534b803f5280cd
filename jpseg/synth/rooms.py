"""Room types and what each holds: size ranges, doors and windows, and the furnishing programs.

Each program places the furniture a room of its type really has, so that the classes carry
context: shower curtains only hang over bathtubs in bathrooms, desks stand against walls with an
office chair and a monitor, tables stand in the open with chairs around them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from jpseg.synth import furniture as F
from jpseg.synth.appearance import Material, jitter_color
from jpseg.synth.layout import Footprint, Opening, Room, make_room
from jpseg.synth.parts import Box, Group, Item

#: ScanNet's sceneType strings for the generated room types.
SCENE_TYPES = {
    "bedroom": "Bedroom / Hotel",
    "living room": "Living room / Lounge",
    "office": "Office",
    "kitchen": "Kitchen",
    "bathroom": "Bathroom",
    "conference room": "Conference Room",
}
ROOM_KINDS = tuple(SCENE_TYPES)


@dataclass(frozen=True)
class RoomSpec:
    width: tuple[float, float]
    depth: tuple[float, float]
    windows: tuple[int, int]
    curtain_p: float


SPECS = {
    "bedroom": RoomSpec((3.0, 5.5), (3.0, 5.0), (0, 2), 0.6),
    "living room": RoomSpec((4.0, 9.0), (3.5, 7.0), (1, 2), 0.55),
    "office": RoomSpec((2.5, 8.0), (2.5, 6.5), (0, 2), 0.2),
    "kitchen": RoomSpec((3.0, 6.0), (2.5, 5.0), (0, 2), 0.2),
    "bathroom": RoomSpec((2.5, 3.8), (2.5, 3.2), (0, 1), 0.1),
    "conference room": RoomSpec((5.0, 9.0), (4.0, 8.0), (1, 3), 0.4),
}


def build_room(rng: np.random.Generator, kind: str) -> Room:
    """A furnished room of the given kind (a key of SCENE_TYPES)."""
    spec = SPECS[kind]
    width, depth = rng.uniform(*spec.width), rng.uniform(*spec.depth)
    if rng.random() < 0.5:
        width, depth = depth, width
    l_shaped = min(width, depth) >= 3.5 and kind != "bathroom" and rng.random() < 0.35
    room = make_room(rng, kind, float(width), float(depth), float(rng.uniform(2.4, 3.0)), l_shaped)
    # a quarter of the scans never got to the door (it is not in the mesh)
    doors = 2 if kind == "conference room" and rng.random() < 0.5 else 1 + int(rng.random() < 0.25)
    _doors(room, rng, 0 if rng.random() < 0.25 else doors)
    anchor, rest = PROGRAMS[kind]
    anchor(room, rng)
    _windows(room, rng, int(rng.integers(spec.windows[0], spec.windows[1] + 1)), spec.curtain_p)
    rest(room, rng)
    _pictures(room, rng, kind)
    _storage_and_clutter(room, rng)
    return room


def _storage_and_clutter(room: Room, rng: np.random.Generator) -> None:
    """What every real room has besides its furniture: open shelving, wall shelves, a column or a
    boxed-in pipe, and things on the floor."""
    for _ in range(int(rng.integers(0, 3))):
        room.place_against_wall(F.shelf_unit(rng), rng, 20)
    for _ in range(int(rng.integers(0, 3))):
        room.place_on_wall(F.wall_shelf(rng), rng, (1.0, 1.8), 0.005)
    if rng.random() < 0.3:
        room.place_against_wall(F.single(F.column(rng, room.height), True, "column", 0.05), rng, 20)
    for _ in range(int(rng.integers(4, 15))):
        room.place_against_wall(F.floor_clutter(rng), rng, 10) or room.place_free(
            F.floor_clutter(rng), rng, 10, True
        )


# ------------------------------------------------------------------------------ doors and windows


def _free_span(
    room: Room, rng: np.random.Generator, width: float, min_wall: float, z0: float, z1: float
) -> tuple[int, float] | None:
    for _ in range(30):
        wi = int(rng.integers(len(room.walls)))
        wall = room.walls[wi]
        if wall.length < max(min_wall, width + 0.4):
            continue
        t = float(rng.uniform(width / 2 + 0.15, wall.length - width / 2 - 0.15))
        clear = all(t + width / 2 + 0.3 <= o.t0 or t - width / 2 - 0.3 >= o.t1 for o in wall.openings)
        if clear and wall.free(t - width / 2, t + width / 2, z0, z1, 0.05):
            return wi, t
    return None


def _doors(room: Room, rng: np.random.Generator, count: int) -> None:
    for _ in range(count):
        w = float(rng.uniform(0.8, 1.0)) * (2 if room.kind == "conference room" and rng.random() < 0.3 else 1)
        h = float(min(room.height - 0.15, rng.uniform(2.0, 2.15)))
        spot = _free_span(room, rng, w, 1.2, 0.0, h)
        if spot is None:
            continue
        wi, t = spot
        wall = room.walls[wi]
        depth = float(rng.uniform(0.04, 0.12))
        wall.openings.append(Opening("door", t - w / 2, t + w / 2, 0.0, h, depth))
        p = wall.point(t)
        room.wall_items += door_items(rng, w, h, depth, (float(p[0]), float(p[1]), wall.yaw), wi)
        front = wall.point(t, 0.5)
        room.reserve(Footprint(front, np.array([w / 2 + 0.15, 0.5]), wall.yaw))


def door_items(rng: np.random.Generator, w: float, h: float, depth: float, pose, wi: int) -> list:
    """A door in its wall opening (recessed, or standing open) with jambs, lintel, handle and
    (sometimes separately annotated) trim."""
    panel = F.mat(rng, F.WOODS + ((0.93, 0.93, 0.9), (0.8, 0.8, 0.78)), "panels", w / 2)
    trim_m = F.mat(rng, ((0.95, 0.95, 0.93),) + F.WOODS[:2])
    handle = F.mat(rng, F.METALS)
    x0, x1 = -w / 2, w / 2
    # a third of the doors stand open: the leaf swung into the room, the doorway a hole
    if rng.random() < 0.3:
        hinge = x1 if rng.random() < 0.5 else x0 + 0.04
        leaf = Box((hinge - 0.04, 0.02, 0.0), (hinge, 0.02 + w - 0.04, h - 0.01), panel)
        knob = Box((hinge - 0.07, w - 0.14, 0.95), (hinge - 0.04, w - 0.1, 1.0), handle)
    else:
        leaf = Box((x0, -depth - 0.04, 0.0), (x1, -depth, h), panel, ("-x", "+x", "-y", "+z", "-z"))
        knob = Box((x1 - 0.1, -depth, 0.95), (x1 - 0.06, -depth + 0.06, 1.0), handle, ("-y",))
    parts = [
        leaf,
        Box((x0 - 0.05, -depth, 0.0), (x0, 0.0, h), trim_m, ("-x", "-y", "+y", "+z", "-z")),
        Box((x1, -depth, 0.0), (x1 + 0.05, 0.0, h), trim_m, ("+x", "-y", "+y", "+z", "-z")),
        Box((x0, -depth, h), (x1, 0.0, h + 0.05), trim_m, ("-x", "+x", "-y", "+y", "+z")),
        knob,
    ]
    trim = [
        Box((x0 - 0.07, 0.0, 0.0), (x0, 0.015, h + 0.07), trim_m, ("-y",)),
        Box((x1, 0.0, 0.0), (x1 + 0.07, 0.015, h + 0.07), trim_m, ("-y",)),
        Box((x0, 0.0, h), (x1, 0.015, h + 0.07), trim_m, ("-y",)),
    ]
    if rng.random() < 0.5:
        return [(Item("door", parts + trim), pose, wi)]
    return [(Item(F.choice(rng, ("door", "doors")), parts), pose, wi), (Item("doorframe", trim), pose, wi)]


def _windows(room: Room, rng: np.random.Generator, count: int, curtain_p: float) -> None:
    for _ in range(count):
        w = float(rng.uniform(0.6, 1.0) if room.kind == "bathroom" else rng.uniform(0.8, 1.8))
        z0 = float(rng.uniform(1.2, 1.5) if room.kind == "bathroom" else rng.uniform(0.7, 1.0))
        z1 = float(min(room.height - 0.15, rng.uniform(1.9, 2.3)))
        spot = _free_span(room, rng, w, 1.0, z0, z1)
        if spot is None:
            continue
        wi, t = spot
        wall = room.walls[wi]
        depth = float(rng.uniform(0.08, 0.25))
        wall.openings.append(Opening("window", t - w / 2, t + w / 2, z0, z1, depth))
        p = wall.point(t)
        pose = (float(p[0]), float(p[1]), wall.yaw)
        room.wall_items.append((window_item(rng, w, z0, z1, depth), pose, wi))
        if rng.random() < 0.35:
            sill = F.mat(rng, ((0.95, 0.95, 0.93),) + F.WOODS[:2])
            room.wall_items.append(
                (
                    Item(
                        "windowsill",
                        [Box((-w / 2 - 0.05, 0.0, z0 - 0.04), (w / 2 + 0.05, 0.05, z0), sill, ("-y",))],
                    ),
                    pose,
                    wi,
                )
            )
        if rng.random() < curtain_p:
            _curtains(room, rng, wi, t, w, z0, z1)
        elif rng.random() < 0.4:
            room.wall_items.append((blinds(rng, w, z0, z1, rng.random() < 0.5), pose, wi))
        elif room.kind != "bathroom" and rng.random() < 0.3:
            room.place_on_wall(F.radiator(rng, min(w, 1.4)), rng, (0.0, 0.0), 0.05, [wi], t_range=(t, t))


def window_item(rng: np.random.Generator, w: float, z0: float, z1: float, depth: float) -> Item:
    """A window: bright glass recessed into the wall opening, frame bars, jambs, lintel and sill."""
    sky = jitter_color(rng, (0.75, 0.82, 0.9), 0.05)
    glass = Material(
        sky, "glass", z1 - z0, jitter_color(rng, (0.95, 0.95, 0.93), 0.03), int(rng.integers(1 << 30))
    )
    frame = F.mat(rng, ((0.95, 0.95, 0.95), (0.3, 0.3, 0.32)) + F.WOODS[:1])
    reveal = F.mat(rng, ((0.9, 0.9, 0.88),))
    x0, x1 = -w / 2, w / 2
    y = -depth
    parts = [
        Box(
            (x0, y - 0.02, z0),
            (x1, y, z1),
            glass,
            ("-x", "+x", "-y", "+z", "-z"),
            float(rng.uniform(0.5, 4.0)),
        ),
        Box((x0 - 0.05, y, z0), (x0, 0.0, z1), reveal, ("-x", "-y", "+y", "+z", "-z")),
        Box((x1, y, z0), (x1 + 0.05, 0.0, z1), reveal, ("+x", "-y", "+y", "+z", "-z")),
        Box((x0, y, z1), (x1, 0.0, z1 + 0.05), reveal, ("-x", "+x", "-y", "+y", "+z")),
        Box((x0, y, z0 - 0.05), (x1, 0.0, z0), reveal, ("-x", "+x", "-y", "+y", "-z")),
    ]
    bars = [(x0, x0 + 0.05), (x1 - 0.05, x1)] + ([(-0.025, 0.025)] if w > 1.0 else [])
    for a, b in bars:
        parts.append(Box((a, y, z0), (b, y + 0.05, z1), frame, ("-y",)))
    for zz in (z0, z1 - 0.05):
        parts.append(Box((x0, y, zz), (x1, y + 0.05, zz + 0.05), frame, ("-y",)))
    return Item("window", parts)


def blinds(rng: np.random.Generator, w: float, z0: float, z1: float, down: bool) -> Item:
    """Window blinds: slats across the opening (let down, or rolled up under the lintel)."""
    m = F.mat(
        rng, ((0.9, 0.89, 0.86), (0.8, 0.78, 0.72), (0.6, 0.6, 0.6)), "stripes", 0.03, (0.7, 0.69, 0.66)
    )
    bottom = z0 + 0.02 if down else z1 - rng.uniform(0.08, 0.3)
    return Item("blinds", [F.box(-w / 2, w / 2, 0.005, 0.03, bottom, z1, m, ("+y",))])


def _curtains(
    room: Room, rng: np.random.Generator, wi: int, t: float, w: float, z0: float, z1: float
) -> None:
    wall = room.walls[wi]
    long = rng.random() < 0.6
    bottom = 0.02 if long else max(0.3, z0 - 0.15)
    top = min(room.height - 0.05, z1 + 0.15)
    offset = float(rng.uniform(0.06, 0.14))
    ext = 0.25
    raw = F.choice(rng, ("curtain", "curtains"))
    pieces = [(-w / 2 - ext, -w / 2 - ext + (w / 2 + ext) * rng.uniform(0.3, 1.0))]
    if rng.random() < 0.7:
        pieces.append((w / 2 + ext - (w / 2 + ext) * rng.uniform(0.3, 1.0), w / 2 + ext))
    p = wall.point(t)
    pose = (float(p[0]), float(p[1]), wall.yaw)
    for a, b in pieces:
        item = F.curtain_item(rng, raw, a, b, offset, bottom, top)
        room.wall_items.append((item, pose, wi))
    wall.occupied.append((t - w / 2 - ext, t + w / 2 + ext, bottom, top))
    if long:
        room.reserve(Footprint(wall.point(t, offset + 0.1), np.array([w / 2 + ext, offset + 0.1]), wall.yaw))


# ------------------------------------------------------------------------------ programs


Make = Callable[[np.random.Generator, Room], Group]
MakeItem = Callable[[np.random.Generator, Room], Item]


@dataclass(frozen=True)
class Step:
    """One line of a furnishing program: how many (a probability of one, or a count range), what
    to build, and where it goes: "wall" (back to a wall), "free" (in the open, axis-aligned),
    "turned" (in the open, any yaw), "auto" (as the group says) or "hang" (on a wall, ``z`` range)."""

    count: float | tuple[int, int]
    make: Make | MakeItem
    where: str = "auto"
    z: tuple[float, float] = (1.0, 1.6)
    gap: float = 0.005
    tries: int = 30

    def run(self, room: Room, rng: np.random.Generator) -> None:
        if isinstance(self.count, tuple):
            n = int(rng.integers(self.count[0], self.count[1] + 1))
        else:
            n = int(rng.random() < self.count)
        for _ in range(n):
            thing = self.make(rng, room)
            if self.where == "hang":
                room.place_on_wall(thing, rng, self.z, self.gap, tries=self.tries)
            elif self.where == "wall" or (self.where == "auto" and thing.against_wall):
                room.place_against_wall(thing, rng, self.tries)
            else:
                room.place_free(thing, rng, self.tries, free_yaw=self.where == "turned")


def _one(make_item: Callable[[np.random.Generator], Item], against_wall: bool, clearance: float) -> Make:
    """A Make for a single item."""
    return lambda rng, room: F.single(make_item(rng), against_wall, "", clearance)


def _rug(rng: np.random.Generator, room: Room) -> Group:
    return F.rug(
        rng, rng.uniform(1.2, min(3.0, room.width * 0.6)), rng.uniform(0.8, min(2.2, room.depth * 0.6))
    )


def _bed(room: Room, rng: np.random.Generator) -> None:
    if not room.place_against_wall(F.bed(rng), rng, 60):
        room.place_against_wall(F.bed(rng, nightstands=False), rng, 60) or room.place_free(
            F.bed(rng, False), rng, 60
        )


def _kitchen_runs(room: Room, rng: np.random.Generator) -> None:
    longest = sorted(range(len(room.walls)), key=lambda i: -room.walls[i].length)
    for k in range(1 + int(rng.random() < 0.4)):
        wall = room.walls[longest[k]]
        run = F.kitchen_run(rng, float(min(wall.length - 0.4, rng.uniform(1.8, 4.0))))
        if not room.place_against_wall(run, rng, 30, [longest[k]]):
            room.place_against_wall(F.kitchen_run(rng, 1.8), rng, 30)


def _toilet(room: Room, rng: np.random.Generator) -> None:
    """Every bathroom has a toilet: against a wall, else wherever it fits."""
    room.place_against_wall(F.toilet(rng), rng, 80) or room.place_free(F.toilet(rng), rng, 60)


def _bath_or_shower(room: Room, rng: np.random.Generator) -> None:
    """A bathtub with its shower curtain (a long one, else a short one), or a walk-in shower."""
    longest = max(room.walls, key=lambda w: w.length)
    if rng.random() < 0.9:
        for length in (longest.length - 0.2, 1.45):
            if room.place_against_wall(F.bathtub(rng, length), rng, 80):
                return
    room.place_against_wall(F.shower(rng), rng, 60)


def _sink_and_mirror(room: Room, rng: np.random.Generator) -> None:
    sink = F.vanity(rng) if rng.random() < 0.6 else F.pedestal_sink(rng)
    if room.place_against_wall(sink, rng, 60) or room.place_against_wall(
        sink := F.pedestal_sink(rng), rng, 60
    ):
        placed = room.placed[-1]
        wall = room.walls[placed.wall]
        t = float(np.dot(np.array(placed.pose[:2]) - wall.p0, wall.direction))
        z = sink.height + rng.uniform(0.2, 0.35)
        room.place_on_wall(F.mirror(rng), rng, (z, z), 0.005, [placed.wall], t_range=(t, t))


def _meeting_table(room: Room, rng: np.random.Generator) -> None:
    longest = max(room.width, room.depth) - 2.0
    for fraction in (1.0, 0.8, 0.6):
        if room.place_free(F.dining_set(rng, "table", longest * fraction), rng, 30):
            return
    room.place_free(F.dining_set(rng, "table"), rng, 40)


def _steps(
    *steps: Step | Callable[[Room, np.random.Generator], None],
) -> Callable[[Room, np.random.Generator], None]:
    """A program running steps (or placement functions) in order."""

    def program(room: Room, rng: np.random.Generator) -> None:
        for step in steps:
            step.run(room, rng) if isinstance(step, Step) else step(room, rng)

    return program


def _other(kind: str | None = None) -> Make:
    return lambda rng, room: F.other_furniture(rng, kind)


_CHAIR = _one(F.chair, False, 0.2)
_CABINET = _one(F.cabinet, True, 0.4)
_TRASH = _other("trash can")

Program = Callable[[Room, np.random.Generator], None]
#: Per room type: the anchor (placed before the windows, so that it finds a wall) and the rest.
PROGRAMS: dict[str, tuple[Program, Program]] = {
    "bedroom": (
        _bed,
        _steps(
            Step(0.6, lambda rng, room: F.wardrobe(rng)),
            Step(0.5, lambda rng, room: F.dresser(rng)),
            Step(0.35, lambda rng, room: F.desk(rng)),
            Step(0.3, lambda rng, room: F.bookshelf(rng)),
            Step(0.6, _CHAIR, "turned"),
            Step(0.4, _rug, "free", tries=20),
            Step((1, 3), _other()),
        ),
    ),
    "living room": (
        _steps(Step(1.0, lambda rng, room: F.sofa_set(rng), tries=60)),
        _steps(
            Step(0.3, lambda rng, room: F.items_group(F.sofa(rng), True, "sofa", 0.4)),
            Step(
                (1, 3),
                _one(lambda rng: F.chair(rng, F.choice(rng, ("armchair", "chair"))), False, 0.3),
                "turned",
            ),
            Step(0.7, _other("tv stand")),
            Step((0, 2), lambda rng, room: F.bookshelf(rng)),
            Step(0.4, _CABINET),
            Step(0.5, lambda rng, room: F.dining_set(rng)),
            Step(0.4, _one(lambda rng: F.table(rng, "side table"), False, 0.2)),
            Step(0.6, _rug, "free", tries=20),
            Step((1, 3), _other()),
        ),
    ),
    "office": (
        _steps(Step(1.0, lambda rng, room: F.desk(rng), tries=40)),
        _steps(
            Step((0, 3), lambda rng, room: F.desk(rng), tries=40),
            Step((0, 2), lambda rng, room: F.bookshelf(rng)),
            Step(
                (1, 2),
                _one(
                    lambda rng: F.cabinet(
                        rng, raw=F.choice(rng, ("file cabinet", "cabinet", "file cabinets"))
                    ),
                    True,
                    0.4,
                ),
            ),
            Step(0.3, lambda rng, room: F.dining_set(rng, "table")),
            Step(0.8, _TRASH),
            Step(0.15, lambda rng, room: F.refrigerator(rng)),
            Step(0.4, lambda rng, room: F.whiteboard(rng), "hang", (0.9, 1.1)),
            Step((1, 4), _CHAIR, "turned"),
            Step((0, 2), _other()),
        ),
    ),
    "kitchen": (
        _kitchen_runs,
        _steps(
            Step(0.9, lambda rng, room: F.refrigerator(rng), tries=40),
            Step(
                0.85,
                lambda rng, room: F.dining_set(rng, F.choice(rng, ("dining table", "table", "round table"))),
            ),
            Step((0, 2), _CHAIR, "turned"),
            Step(0.7, _TRASH),
            Step(0.3, _CABINET),
            Step((0, 2), _other()),
        ),
    ),
    "bathroom": (
        _steps(_bath_or_shower, _toilet),
        _steps(
            _sink_and_mirror,
            Step(0.6, _TRASH),
            Step(0.25, _other("washing machine")),
            Step(0.3, _one(lambda rng: F.cabinet(rng, raw="bathroom cabinet"), True, 0.4)),
            Step((0, 2), lambda rng, room: F.towel(rng), "hang", (0.9, 1.3), 0.01),
        ),
    ),
    "conference room": (
        _meeting_table,
        _steps(
            Step(
                (3, 10),
                _one(lambda rng: F.chair(rng, F.choice(rng, ("chair", "office chair"))), True, 0.1),
                tries=10,
            ),
            Step(0.5, _CABINET),
            Step(
                0.4, lambda rng, room: F.other_furniture(rng, F.choice(rng, ("tv stand", "stand", "bench")))
            ),
            Step(0.25, lambda rng, room: F.desk(rng)),
            Step(0.6, lambda rng, room: F.whiteboard(rng), "hang", (0.9, 1.1)),
            Step(0.3, lambda rng, room: F.tv(rng), "hang", (1.0, 1.4), 0.02),
            Step(0.6, _TRASH),
            Step((0, 2), _other()),
        ),
    ),
}

_PICTURES = {
    "bedroom": (0, 3),
    "living room": (0, 4),
    "office": (0, 2),
    "kitchen": (0, 1),
    "bathroom": (0, 1),
    "conference room": (0, 2),
}


def _pictures(room: Room, rng: np.random.Generator, kind: str) -> None:
    lo, hi = _PICTURES[kind]
    for _ in range(int(rng.integers(lo, hi + 1))):
        room.place_on_wall(F.picture(rng), rng, (1.0, 1.7), float(rng.uniform(0.0, 0.008)))
