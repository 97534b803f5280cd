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
from jpseg.synth.parts import Box, Item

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
    "bedroom": RoomSpec((3.0, 5.5), (3.0, 5.0), (0, 2), 0.8),
    "living room": RoomSpec((4.0, 8.0), (3.5, 6.5), (1, 2), 0.7),
    "office": RoomSpec((3.0, 7.0), (3.0, 6.0), (0, 2), 0.3),
    "kitchen": RoomSpec((3.0, 6.0), (2.5, 5.0), (0, 2), 0.3),
    "bathroom": RoomSpec((2.5, 4.0), (2.5, 3.5), (0, 1), 0.15),
    "conference room": RoomSpec((5.0, 9.0), (4.0, 7.0), (1, 3), 0.6),
}


def build_room(rng: np.random.Generator, kind: str) -> Room:
    """A furnished room of the given kind (a key of SCENE_TYPES)."""
    spec = SPECS[kind]
    width, depth = rng.uniform(*spec.width), rng.uniform(*spec.depth)
    if rng.random() < 0.5:
        width, depth = depth, width
    l_shaped = min(width, depth) >= 3.5 and kind != "bathroom" and rng.random() < 0.35
    room = make_room(rng, kind, float(width), float(depth), float(rng.uniform(2.4, 3.0)), l_shaped)
    _doors(room, rng, 2 if kind == "conference room" and rng.random() < 0.5 else 1 + int(rng.random() < 0.25))
    anchor, rest = PROGRAMS[kind]
    anchor(room, rng)
    _windows(room, rng, int(rng.integers(spec.windows[0], spec.windows[1] + 1)), spec.curtain_p)
    rest(room, rng)
    _pictures(room, rng, kind)
    for _ in range(int(rng.integers(0, 4))):
        room.place_against_wall(F.floor_clutter(rng), rng, 10) or room.place_free(
            F.floor_clutter(rng), rng, 10, True
        )
    return room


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
    """A door recessed into its wall opening, with jambs, lintel, handle and (sometimes separate) trim."""
    panel = F.mat(rng, F.WOODS + ((0.93, 0.93, 0.9), (0.8, 0.8, 0.78)), "panels", w / 2)
    trim_m = F.mat(rng, ((0.95, 0.95, 0.93),) + F.WOODS[:2])
    handle = F.mat(rng, F.METALS)
    x0, x1 = -w / 2, w / 2
    parts = [Box((x0, -depth - 0.04, 0.0), (x1, -depth, h), panel, ("-x", "+x", "-y", "+z", "-z")),
             Box((x0 - 0.05, -depth, 0.0), (x0, 0.0, h), trim_m, ("-x", "-y", "+y", "+z", "-z")),
             Box((x1, -depth, 0.0), (x1 + 0.05, 0.0, h), trim_m, ("+x", "-y", "+y", "+z", "-z")),
             Box((x0, -depth, h), (x1, 0.0, h + 0.05), trim_m, ("-x", "+x", "-y", "+y", "+z")),
             Box((x1 - 0.1, -depth, 0.95), (x1 - 0.06, -depth + 0.06, 1.0), handle, ("-y",))]  # fmt: skip
    trim = [Box((x0 - 0.07, 0.0, 0.0), (x0, 0.015, h + 0.07), trim_m, ("-y",)),
            Box((x1, 0.0, 0.0), (x1 + 0.07, 0.015, h + 0.07), trim_m, ("-y",)),
            Box((x0, 0.0, h), (x1, 0.015, h + 0.07), trim_m, ("-y",))]  # fmt: skip
    if rng.random() < 0.5:
        return [(Item("door", parts + trim), pose, wi)]
    return [(Item(F._choice(rng, ("door", "doors")), parts), pose, wi), (Item("doorframe", trim), pose, wi)]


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
    parts = [Box((x0, y - 0.02, z0), (x1, y, z1), glass, ("-x", "+x", "-y", "+z", "-z"), float(rng.uniform(0.5, 4.0))),
             Box((x0 - 0.05, y, z0), (x0, 0.0, z1), reveal, ("-x", "-y", "+y", "+z", "-z")),
             Box((x1, y, z0), (x1 + 0.05, 0.0, z1), reveal, ("+x", "-y", "+y", "+z", "-z")),
             Box((x0, y, z1), (x1, 0.0, z1 + 0.05), reveal, ("-x", "+x", "-y", "+y", "+z")),
             Box((x0, y, z0 - 0.05), (x1, 0.0, z0), reveal, ("-x", "+x", "-y", "+y", "-z"))]  # fmt: skip
    bars = [(x0, x0 + 0.05), (x1 - 0.05, x1)] + ([(-0.025, 0.025)] if w > 1.0 else [])
    for a, b in bars:
        parts.append(Box((a, y, z0), (b, y + 0.05, z1), frame, ("-y",)))
    for zz in (z0, z1 - 0.05):
        parts.append(Box((x0, y, zz), (x1, y + 0.05, zz + 0.05), frame, ("-y",)))
    return Item("window", parts)


def _curtains(
    room: Room, rng: np.random.Generator, wi: int, t: float, w: float, z0: float, z1: float
) -> None:
    wall = room.walls[wi]
    long = rng.random() < 0.6
    bottom = 0.02 if long else max(0.3, z0 - 0.15)
    top = min(room.height - 0.05, z1 + 0.15)
    offset = float(rng.uniform(0.06, 0.14))
    ext = 0.25
    raw = F._choice(rng, ("curtain", "curtains"))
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


def _maybe(rng: np.random.Generator, p: float) -> bool:
    return bool(rng.random() < p)


def _wall_or_free(room: Room, rng: np.random.Generator, group) -> bool:
    return room.place_against_wall(group, rng) if group.against_wall else room.place_free(group, rng)


def _rug(room: Room, rng: np.random.Generator) -> None:
    room.place_free(
        F.rug(
            rng, rng.uniform(1.2, min(3.0, room.width * 0.6)), rng.uniform(0.8, min(2.2, room.depth * 0.6))
        ),
        rng,
        20,
    )


def bedroom_anchor(room: Room, rng: np.random.Generator) -> None:
    if not room.place_against_wall(F.bed(rng), rng, 60):
        room.place_against_wall(F.bed(rng, nightstands=False), rng, 60) or room.place_free(
            F.bed(rng, False), rng, 60
        )


def bedroom(room: Room, rng: np.random.Generator) -> None:
    if _maybe(rng, 0.6):
        room.place_against_wall(F.wardrobe(rng), rng)
    if _maybe(rng, 0.5):
        room.place_against_wall(F.dresser(rng), rng)
    if _maybe(rng, 0.35):
        room.place_against_wall(F.desk(rng), rng)
    if _maybe(rng, 0.3):
        room.place_against_wall(F.bookshelf(rng), rng)
    if _maybe(rng, 0.35):
        room.place_free(F._single(F.chair(rng), False, "chair", 0.2), rng, free_yaw=True)
    if _maybe(rng, 0.4):
        _rug(room, rng)
    for _ in range(int(rng.integers(0, 3))):
        _wall_or_free(room, rng, F.other_furniture(rng))


def living_room_anchor(room: Room, rng: np.random.Generator) -> None:
    room.place_against_wall(F.sofa_set(rng), rng, 60)


def living_room(room: Room, rng: np.random.Generator) -> None:
    if _maybe(rng, 0.3):
        room.place_against_wall(F._single(F.sofa(rng), True, "sofa", 0.4), rng)
    for _ in range(int(rng.integers(1, 3))):
        room.place_free(F._single(F.chair(rng, "armchair"), False, "armchair", 0.3), rng, free_yaw=True)
    if _maybe(rng, 0.7):
        room.place_against_wall(F.other_furniture(rng, "tv stand"), rng)
    for _ in range(int(rng.integers(0, 3))):
        room.place_against_wall(F.bookshelf(rng), rng)
    if _maybe(rng, 0.4):
        room.place_against_wall(F._single(F.cabinet(rng), True, "cabinet", 0.4), rng)
    if _maybe(rng, 0.35):
        room.place_free(F.dining_set(rng), rng)
    if _maybe(rng, 0.4):
        room.place_free(F._single(F.table(rng, "side table"), False, "table", 0.2), rng)
    if _maybe(rng, 0.6):
        _rug(room, rng)
    for _ in range(int(rng.integers(0, 3))):
        _wall_or_free(room, rng, F.other_furniture(rng))


def office_anchor(room: Room, rng: np.random.Generator) -> None:
    room.place_against_wall(F.desk(rng), rng, 40)


def office(room: Room, rng: np.random.Generator) -> None:
    for _ in range(int(rng.integers(0, 4))):
        room.place_against_wall(F.desk(rng), rng, 40)
    for _ in range(int(rng.integers(0, 3))):
        room.place_against_wall(F.bookshelf(rng), rng)
    for _ in range(int(rng.integers(1, 3))):
        room.place_against_wall(F._single(F.cabinet(rng, raw=F._choice(rng, ("file cabinet", "cabinet", "file cabinets"))), True,
                                          "cabinet", 0.4), rng)  # fmt: skip
    if _maybe(rng, 0.3):
        room.place_free(F.dining_set(rng, "table"), rng)
    if _maybe(rng, 0.8):
        room.place_against_wall(F.other_furniture(rng, "trash can"), rng)
    if _maybe(rng, 0.15):
        room.place_against_wall(F.refrigerator(rng), rng)
    if _maybe(rng, 0.4):
        room.place_on_wall(F.whiteboard(rng), rng, (0.9, 1.1))
    if _maybe(rng, 0.3):
        room.place_free(F._single(F.chair(rng), False, "chair", 0.2), rng, free_yaw=True)


def kitchen_anchor(room: Room, rng: np.random.Generator) -> None:
    longest = sorted(range(len(room.walls)), key=lambda i: -room.walls[i].length)
    for k in range(1 + int(rng.random() < 0.4)):
        wall = room.walls[longest[k]]
        run = F.kitchen_run(rng, float(min(wall.length - 0.4, rng.uniform(1.8, 4.0))))
        if not room.place_against_wall(run, rng, 30, [longest[k]]):
            room.place_against_wall(F.kitchen_run(rng, 1.8), rng, 30)


def kitchen(room: Room, rng: np.random.Generator) -> None:
    if _maybe(rng, 0.9):
        room.place_against_wall(F.refrigerator(rng), rng, 40)
    if _maybe(rng, 0.6):
        room.place_free(F.dining_set(rng, F._choice(rng, ("dining table", "table", "round table"))), rng)
    if _maybe(rng, 0.7):
        room.place_against_wall(F.other_furniture(rng, "trash can"), rng)
    if _maybe(rng, 0.3):
        room.place_against_wall(F._single(F.cabinet(rng), True, "cabinet", 0.4), rng)


def bathroom_anchor(room: Room, rng: np.random.Generator) -> None:
    if _maybe(rng, 0.85):
        longest = max(room.walls, key=lambda w: w.length)
        room.place_against_wall(F.bathtub(rng, longest.length - 0.2), rng, 60)


def bathroom(room: Room, rng: np.random.Generator) -> None:
    room.place_against_wall(F.toilet(rng), rng, 60)
    sink = F.vanity(rng) if _maybe(rng, 0.6) else F.pedestal_sink(rng)
    if room.place_against_wall(sink, rng, 60):
        placed = room.placed[-1]
        wall = room.walls[placed.wall]
        t = float(np.dot(np.array(placed.pose[:2]) - wall.p0, wall.direction))
        z = sink.height + rng.uniform(0.2, 0.35)
        room.place_on_wall(F.mirror(rng), rng, (z, z), 0.005, [placed.wall], t_range=(t, t))
    if _maybe(rng, 0.6):
        room.place_against_wall(F.other_furniture(rng, "trash can"), rng)
    if _maybe(rng, 0.25):
        room.place_against_wall(F.other_furniture(rng, "washing machine"), rng)
    if _maybe(rng, 0.3):
        room.place_against_wall(F._single(F.cabinet(rng, raw="bathroom cabinet"), True, "cabinet", 0.4), rng)
    for _ in range(int(rng.integers(0, 3))):
        room.place_on_wall(F.towel(rng), rng, (0.9, 1.3), 0.01)


def conference_room_anchor(room: Room, rng: np.random.Generator) -> None:
    longest = max(room.width, room.depth) - 2.0
    if not room.place_free(F.dining_set(rng, "table", longest), rng, 80):
        room.place_free(F.dining_set(rng, "table"), rng, 40)


def conference_room(room: Room, rng: np.random.Generator) -> None:
    for _ in range(int(rng.integers(0, 5))):
        c = F._single(F.chair(rng, F._choice(rng, ("chair", "office chair"))), True, "chair", 0.1)
        room.place_against_wall(c, rng, 10)
    if _maybe(rng, 0.5):
        room.place_against_wall(F._single(F.cabinet(rng), True, "cabinet", 0.4), rng)
    if _maybe(rng, 0.4):
        room.place_against_wall(F.other_furniture(rng, F._choice(rng, ("tv stand", "stand", "bench"))), rng)
    if _maybe(rng, 0.25):
        room.place_against_wall(F.desk(rng), rng)
    if _maybe(rng, 0.6):
        room.place_on_wall(F.whiteboard(rng), rng, (0.9, 1.1))
    elif _maybe(rng, 0.6):
        room.place_on_wall(F.tv(rng), rng, (1.0, 1.4), 0.02)
    if _maybe(rng, 0.6):
        room.place_against_wall(F.other_furniture(rng, "trash can"), rng)


Program = Callable[[Room, np.random.Generator], None]
#: Per room type: the anchor (placed before the windows, so it gets a wall) and the rest.
PROGRAMS: dict[str, tuple[Program, Program]] = {
    "bedroom": (bedroom_anchor, bedroom),
    "living room": (living_room_anchor, living_room),
    "office": (office_anchor, office),
    "kitchen": (kitchen_anchor, kitchen),
    "bathroom": (bathroom_anchor, bathroom),
    "conference room": (conference_room_anchor, conference_room),
}

_PICTURES = {"bedroom": (1, 4), "living room": (2, 6), "office": (0, 3), "kitchen": (0, 2), "bathroom": (0, 1),
             "conference room": (0, 3)}  # fmt: skip


def _pictures(room: Room, rng: np.random.Generator, kind: str) -> None:
    lo, hi = _PICTURES[kind]
    for _ in range(int(rng.integers(lo, hi + 1))):
        room.place_on_wall(F.picture(rng), rng, (1.0, 1.7), float(rng.uniform(0.0, 0.008)))
