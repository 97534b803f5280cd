"""Furniture and props built from parts, with per-class variation in size, shape and colour.

Real rooms hold furniture of many shapes (straight and L-shaped sofas, beds with different
headboards, dining, office and arm chairs, kitchen runs, vanities, open shelving) in washed-out
real materials, with clutter on almost every surface: pillows and blankets on beds and sofas,
books, boxes, lamps and objects on tables, desks and shelves, boxes, bags and clothes on the
floor. Every builder takes a random generator and returns a :class:`Group` in its own frame:
footprint centred on the origin, front towards +y, the back edge at ``y = -half[1]`` (the wall
side). Raw category names are keys of ScanNet's label map (checked by the tests), so clutter
carries its real nyu40 id (pillow, box, books, lamp, clothes, bag, shelves, otherprop, ...).
"""

from __future__ import annotations

import numpy as np

from jpseg.synth.appearance import Material, jitter_color
from jpseg.synth.parts import Box, Cylinder, Group, Item, Sheet, compose, shift_item, shifted

#: Palettes of real materials as fused scans show them (``real_scan_appearance.md``: real scans are
#: more saturated than washed-out renders, S median 0.26; doors and cabinets of wood reach S 0.5):
#: oak, beech, walnut, birch, dark stain, cherry, pine.
WOODS = (
    (0.6, 0.41, 0.24),
    (0.72, 0.53, 0.34),
    (0.42, 0.28, 0.17),
    (0.8, 0.67, 0.47),
    (0.28, 0.19, 0.13),
    (0.56, 0.3, 0.17),
    (0.78, 0.58, 0.32),
)
FABRICS = (
    (0.4, 0.42, 0.47),
    (0.55, 0.34, 0.3),
    (0.36, 0.43, 0.35),
    (0.64, 0.58, 0.5),
    (0.12, 0.12, 0.13),
    (0.38, 0.44, 0.56),
    (0.62, 0.55, 0.4),
    (0.76, 0.73, 0.68),
    (0.56, 0.49, 0.45),
    (0.16, 0.2, 0.34),
    (0.52, 0.16, 0.14),
    (0.2, 0.34, 0.26),
    (0.68, 0.52, 0.22),
    (0.07, 0.07, 0.08),
)
LAMINATES = ((0.88, 0.88, 0.86), (0.72, 0.72, 0.71), (0.32, 0.32, 0.33), (0.82, 0.76, 0.64))
METALS = ((0.7, 0.72, 0.75), (0.25, 0.25, 0.27), (0.85, 0.86, 0.88), (0.1, 0.1, 0.11))
CERAMIC = (0.93, 0.93, 0.92)


def pick(rng: np.random.Generator, options) -> tuple[float, float, float]:
    """One of the colours in ``options``, varied a little."""
    return jitter_color(rng, options[int(rng.integers(len(options)))])


def mat(
    rng: np.random.Generator,
    options,
    texture: str = "plain",
    scale: float = 0.5,
    accent: tuple[float, float, float] | None = None,
) -> Material:
    """A material with a base colour drawn from ``options`` and a random texture seed."""
    base = pick(rng, options)
    acc = accent if accent is not None else tuple(float(c) * 0.6 for c in base)
    return Material(base, texture, scale, acc, int(rng.integers(1 << 30)))


def box(
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    z0: float,
    z1: float,
    m: Material,
    skip: tuple[str, ...] = (),
    rounding: float = 0.004,
    sag: float = 0.0,
) -> Box:
    """A box part from its x, y and z ranges (edges bevelled by ``rounding``, top sagging by ``sag``)."""
    return Box((x0, y0, z0), (x1, y1, z1), m, skip, 0.0, rounding, sag)


def soft(
    rng: np.random.Generator,
    x0: float,
    x1: float,
    y0: float,
    y1: float,
    z0: float,
    z1: float,
    m: Material,
    skip: tuple[str, ...] = (),
) -> Box:
    """An upholstered box: round edges, a top that sags where it is sat on."""
    r = float(rng.uniform(0.03, 0.07))
    return box(x0, x1, y0, y1, z0, z1, m, skip, r, float(rng.uniform(0.005, 0.025)))


def legs(hx: float, hy: float, z1: float, t: float, m: Material, inset: float = 0.02) -> list[Box]:
    """Four square legs of side ``t`` under a rectangle of half-size (hx, hy)."""
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = sx * (hx - inset - t / 2), sy * (hy - inset - t / 2)
            out.append(box(cx - t / 2, cx + t / 2, cy - t / 2, cy + t / 2, 0.0, z1, m))
    return out


def choice(rng: np.random.Generator, options: tuple[str, ...]) -> str:
    """One of the strings in ``options``, uniformly."""
    return options[int(rng.integers(len(options)))]


def single(item: Item, against_wall: bool, name: str, clearance: float = 0.1) -> Group:
    """A group of one item, its footprint the item's extent around its origin."""
    lo, hi = item.extent()
    half = (float(max(-lo[0], hi[0])), float(max(-lo[1], hi[1])))
    return Group([item], half, against_wall, clearance, name)


# ------------------------------------------------------------------------------- seating and beds


def chair(rng: np.random.Generator, kind: str | None = None) -> Item:
    """A chair: four-legged, office (pedestal and star base) or armchair."""
    kind = kind or choice(rng, ("chair", "chair", "office chair", "armchair"))
    if kind == "armchair":
        w, d = rng.uniform(0.7, 0.9), rng.uniform(0.7, 0.9)
        fab = mat(rng, FABRICS, "fabric", 0.3)
        seat = rng.uniform(0.38, 0.45)
        return Item(
            "armchair",
            [
                soft(rng, -w / 2, w / 2, -d / 2, d / 2, 0.05, seat, fab),
                soft(
                    rng, -w / 2, w / 2, -d / 2, -d / 2 + 0.18, seat - 0.05, seat + rng.uniform(0.35, 0.5), fab
                ),
                soft(rng, -w / 2, -w / 2 + 0.14, -d / 2 + 0.18, d / 2, seat - 0.05, seat + 0.2, fab),
                soft(rng, w / 2 - 0.14, w / 2, -d / 2 + 0.18, d / 2, seat - 0.05, seat + 0.2, fab),
            ],
            hides_floor=True,
        )
    w, d = rng.uniform(0.42, 0.55), rng.uniform(0.42, 0.55)
    seat = rng.uniform(0.43, 0.5)
    back_h = rng.uniform(0.35, 0.55)
    if kind == "office chair":
        fab = mat(rng, FABRICS[:2] + FABRICS[4:5], "plain", 0.3)
        metal = mat(rng, METALS)
        parts = [Cylinder((0.0, 0.0), 0.03, 0.08, seat - 0.06, metal, top=False)]
        for a in np.linspace(0, 2 * np.pi, 5, endpoint=False) + rng.uniform(0, 1):
            # a star base: five arms from the pedestal, a castor on the floor at each tip
            for r in (0.06, 0.12, 0.18, 0.24):
                cx, cy = r * np.cos(a), r * np.sin(a)
                parts.append(box(cx - 0.035, cx + 0.035, cy - 0.035, cy + 0.035, 0.04, 0.08, metal))
            parts.append(Cylinder((0.27 * np.cos(a), 0.27 * np.sin(a)), 0.025, 0.0, 0.05, metal))
        parts += [
            box(-w / 2, w / 2, -d / 2, d / 2, seat - 0.06, seat + 0.02, fab, (), 0.03, 0.01),
            box(
                -w / 2 + 0.03,
                w / 2 - 0.03,
                -d / 2,
                -d / 2 + 0.07,
                seat + 0.06,
                seat + 0.08 + back_h,
                fab,
                (),
                0.03,
            ),
        ]
        if rng.random() < 0.7:  # armrests on posts
            for sx in (-1, 1):
                x = sx * (w / 2 + 0.02)
                parts += [
                    box(x - 0.025, x + 0.025, -0.05, 0.03, seat, seat + 0.2, metal),
                    box(
                        x - 0.04,
                        x + 0.04,
                        -d / 2 + 0.05,
                        d / 2 - 0.08,
                        seat + 0.2,
                        seat + 0.24,
                        fab,
                        (),
                        0.015,
                    ),
                ]
        return Item("office chair", parts)
    wood = mat(rng, WOODS + METALS[1:2], "grain", 0.2)
    seat_m = mat(rng, FABRICS + WOODS[:2], "plain", 0.3) if rng.random() < 0.6 else wood
    parts = legs(w / 2, d / 2, seat - 0.04, 0.035, wood)
    parts += [
        box(
            -w / 2,
            w / 2,
            -d / 2,
            d / 2,
            seat - 0.04,
            seat + (0.02 if seat_m is not wood else 0.0),
            seat_m,
            (),
            0.015,
        )
    ]
    if rng.random() < 0.5:  # a solid back
        parts.append(box(-w / 2, w / 2, -d / 2, -d / 2 + 0.03, seat, seat + back_h, wood, (), 0.01))
    else:  # two posts and a top rail
        parts += [
            box(-w / 2, -w / 2 + 0.035, -d / 2, -d / 2 + 0.03, seat, seat + back_h, wood),
            box(w / 2 - 0.035, w / 2, -d / 2, -d / 2 + 0.03, seat, seat + back_h, wood),
            box(-w / 2, w / 2, -d / 2, -d / 2 + 0.03, seat + back_h * 0.55, seat + back_h, wood, (), 0.01),
        ]
    return Item("chair", parts)


def pillow(rng: np.random.Generator, cx: float, cy: float, z: float, w: float, d: float = 0.4) -> Item:
    """A pillow or cushion: a puffed box (round edges, a top that bulges)."""
    fab = mat(
        rng,
        FABRICS + ((0.86, 0.85, 0.82),),
        choice(rng, ("fabric", "fabric", "stripes")),
        0.1,
        accent=pick(rng, FABRICS),
    )
    t = rng.uniform(0.1, 0.18)
    return Item(
        choice(rng, ("pillow", "pillows", "cushion")),
        [box(cx - w / 2, cx + w / 2, cy - d / 2, cy + d / 2, z, z + t, fab, (), t * 0.45, -0.03)],
    )


def clothes(rng: np.random.Generator, cx: float, cy: float, z: float, w: float, d: float) -> Item:
    """A heap of clothes (or a jacket, a towel): a low, lumpy, sagging pile."""
    m = mat(rng, FABRICS, "fabric", 0.2)
    t = rng.uniform(0.04, 0.12)
    return Item(
        choice(rng, ("clothes", "clothing", "clothes", "jacket", "towel")),
        [box(cx - w / 2, cx + w / 2, cy - d / 2, cy + d / 2, z, z + t, m, (), t * 0.45, -t * 0.5)],
    )


def bed(rng: np.random.Generator, nightstands: bool = True) -> Group:
    """A bed: frame, a rounded mattress that sags, a headboard (panel, padded or tall), pillows, often
    a blanket hanging over the sides and clothes on it; nightstands (and lamps) beside it."""
    w = float(rng.choice([0.95, 1.4, 1.6, 1.8])) + rng.uniform(-0.05, 0.05)
    length = rng.uniform(1.95, 2.15)
    hy = length / 2
    frame = mat(rng, WOODS + FABRICS[:3], "grain", 0.3)
    linen = mat(rng, FABRICS + ((0.86, 0.86, 0.84),) * 3, choice(rng, ("fabric", "stripes", "checks")), 0.12)
    mattress_top = rng.uniform(0.45, 0.6)
    head = mattress_top + rng.uniform(0.3, 0.75)
    parts = [
        box(-w / 2, w / 2, -hy, hy, 0.05, mattress_top - 0.2, frame, (), 0.01),
        soft(
            rng, -w / 2 + 0.02, w / 2 - 0.02, -hy + 0.06, hy - 0.02, mattress_top - 0.22, mattress_top, linen
        ),
    ]
    family = choice(rng, ("panel", "padded", "tall"))
    if family == "padded":
        parts.append(
            soft(
                rng,
                -w / 2 - 0.03,
                w / 2 + 0.03,
                -hy - 0.02,
                -hy + 0.09,
                0.05,
                head,
                mat(rng, FABRICS, "fabric", 0.2),
            )
        )
    else:
        parts.append(
            box(
                -w / 2,
                w / 2,
                -hy,
                -hy + 0.06,
                0.05,
                head + (0.3 if family == "tall" else 0.0),
                frame,
                (),
                0.01,
            )
        )
        if rng.random() < 0.5:  # a footboard
            parts.append(box(-w / 2, w / 2, hy - 0.05, hy, 0.05, mattress_top + 0.1, frame, (), 0.01))
    items = [Item(choice(rng, ("bed", "bed", "mattress")), parts, hides_floor=True)]
    n_pillows = int(rng.integers(1, 3)) * (1 if w < 1.2 else 2)
    for k in range(n_pillows):
        cols = 1 if w < 1.2 else 2
        cx = 0.0 if cols == 1 else ((k % cols) - 0.5) * w / 2
        items.append(
            pillow(
                rng,
                cx + rng.normal(0, 0.03),
                -hy + 0.3 + 0.12 * (k // cols),
                mattress_top - 0.01 + 0.08 * (k // cols),
                min(0.6, w / cols - 0.1),
                0.38,
            )
        )
    if rng.random() < 0.75:
        y0 = rng.uniform(-hy + 0.45, 0.2)
        blanket = mat(
            rng, FABRICS, choice(rng, ("fabric", "checks", "stripes")), 0.15, accent=pick(rng, FABRICS)
        )
        items.append(
            Item(
                "blanket",
                [
                    box(
                        -w / 2 - 0.03,
                        w / 2 + 0.03,
                        y0,
                        hy + 0.03,
                        mattress_top - rng.uniform(0.15, 0.3),
                        mattress_top + 0.04,
                        blanket,
                        (),
                        0.035,
                        0.015,
                    )
                ],
            )
        )
    if rng.random() < 0.3:
        items.append(
            clothes(
                rng,
                rng.uniform(-w / 4, w / 4),
                rng.uniform(0.0, hy - 0.3),
                mattress_top + 0.03,
                rng.uniform(0.3, 0.6),
                rng.uniform(0.25, 0.5),
            )
        )
    half_w = w / 2
    sides = [s for s in (-1, 1) if rng.random() < 0.75 and nightstands]
    for s in sides:
        nw = rng.uniform(0.4, 0.55)
        stand = nightstand(rng, nw)
        x = s * (w / 2 + 0.05 + nw / 2)
        for it in stand:
            it.pose = compose((x, -hy + 0.25, 0.0), it.pose)
        items += stand
        half_w = max(half_w, abs(x) + nw / 2)
    return Group(items, (half_w, hy), True, 0.4, "bed")


def nightstand(rng: np.random.Generator, w: float) -> list[Item]:
    h = rng.uniform(0.45, 0.65)
    wood = mat(rng, WOODS + LAMINATES[:1], "panels", rng.uniform(0.15, 0.25))
    items = [Item("nightstand", [box(-w / 2, w / 2, -0.2, 0.2, 0.0, h, wood)], hides_floor=True)]
    if rng.random() < 0.7:
        items.append(lamp(rng, h))
    return items


def lamp(rng: np.random.Generator, z: float, at: tuple[float, float] = (0.0, 0.0)) -> Item:
    """A table lamp standing at ``at`` on a surface at height ``z``."""
    base = mat(rng, METALS + WOODS[:2])
    shade = mat(rng, ((0.9, 0.87, 0.78), (0.85, 0.82, 0.74), (0.3, 0.3, 0.3)), "fabric", 0.1)
    r = rng.uniform(0.1, 0.16)
    return Item(
        choice(rng, ("lamp", "table lamp")),
        [
            Cylinder(at, 0.06, z, z + 0.03, base),
            Cylinder(at, 0.015, z + 0.03, z + 0.3, base, top=False),
            Cylinder(at, r, z + 0.25, z + 0.45, shade),
        ],
    )


def sofa(rng: np.random.Generator) -> list[Item]:
    """A sofa (straight, or L-shaped with a chaise) of rounded, sagging upholstery, with cushions
    against its back."""
    seats = int(rng.integers(2, 4))
    w = seats * rng.uniform(0.6, 0.75) + 0.4
    d = rng.uniform(0.85, 1.0)
    fab = mat(rng, FABRICS, "fabric", 0.3)
    seat = rng.uniform(0.4, 0.46)
    arm = rng.uniform(0.15, 0.25)
    back = seat + rng.uniform(0.35, 0.5)
    parts = [
        soft(rng, -w / 2, w / 2, -d / 2, d / 2, 0.05, seat - 0.12, fab),
        soft(rng, -w / 2, w / 2, -d / 2, -d / 2 + 0.22, seat - 0.12, back, fab),
        soft(rng, -w / 2, -w / 2 + arm, -d / 2 + 0.22, d / 2, seat - 0.12, seat + 0.18, fab),
    ]
    chaise = rng.random() < 0.4
    cw = (w - arm * (1 if chaise else 2)) / seats
    if chaise:  # an L: the right-hand seat runs forward
        reach = rng.uniform(0.6, 0.9)
        parts += [
            soft(rng, w / 2 - cw, w / 2, d / 2, d / 2 + reach, 0.05, seat - 0.12, fab),
            soft(rng, w / 2 - cw + 0.01, w / 2 - 0.01, d / 2, d / 2 + reach - 0.02, seat - 0.12, seat, fab),
            soft(rng, w / 2 - 0.2, w / 2, -d / 2 + 0.22, d / 2 + reach, seat - 0.12, seat + 0.12, fab),
        ]
    else:
        parts.append(soft(rng, w / 2 - arm, w / 2, -d / 2 + 0.22, d / 2, seat - 0.12, seat + 0.18, fab))
    for k in range(seats):
        x0 = -w / 2 + arm + k * cw
        parts.append(
            soft(rng, x0 + 0.01, x0 + cw - 0.01, -d / 2 + 0.22, d / 2 - 0.02, seat - 0.12, seat, fab)
        )
    items = [Item(choice(rng, ("sofa", "couch")), parts, hides_floor=True)]
    for _ in range(int(rng.integers(0, seats + 2))):
        x = -w / 2 + arm + rng.uniform(0.2, w - 2 * arm - 0.2)
        items.append(pillow(rng, x, -d / 2 + 0.32, seat, rng.uniform(0.35, 0.5), 0.18))
    return items


def items_group(items: list[Item], against_wall: bool, name: str, clearance: float = 0.1) -> Group:
    """A group of items, its footprint their joint extent around the origin."""
    lo = np.min([it.extent()[0] for it in items], axis=0)
    hi = np.max([it.extent()[1] for it in items], axis=0)
    half = (float(max(-lo[0], hi[0])), float(max(-lo[1], hi[1])))
    return Group(items, half, against_wall, clearance, name)


def sofa_set(rng: np.random.Generator) -> Group:
    """A sofa against a wall with a coffee table in front (with things on it)."""
    items = sofa(rng)
    lo, hi = items[0].extent()
    front = hi[1]
    if rng.random() < 0.85:
        t = table(rng, "coffee table")
        t.pose = (-0.4 if hi[1] - lo[1] > 1.2 else 0.0, front + 0.4 + 0.3, 0.0)
        items.append(t)
        top = float(t.extent()[1][2])
        for _ in range(int(rng.integers(0, 4))):
            items.append(
                small_prop(rng, t.pose[0] + rng.uniform(-0.3, 0.3), t.pose[1] + rng.uniform(-0.15, 0.15), top)
            )
        front = front + 0.4 + 0.6
    shift = (lo[1] + front) / 2
    for it in items:
        it.pose = (it.pose[0], it.pose[1] - shift, it.pose[2])
    half = (float(max(-lo[0], hi[0])), float((front - lo[1]) / 2))
    return Group(items, half, True, 0.5, "sofa")


# ------------------------------------------------------------------------------- tables and desks


def table(rng: np.random.Generator, kind: str | None = None) -> Item:
    """A table: dining, coffee, side or round; legs or a pedestal."""
    kind = kind or choice(rng, ("table", "dining table", "round table", "table"))
    wood = mat(rng, WOODS + LAMINATES, "grain", 0.25)
    if kind == "coffee table":
        w, d, h = rng.uniform(0.8, 1.3), rng.uniform(0.45, 0.7), rng.uniform(0.35, 0.48)
    elif kind in ("side table", "end table"):
        w, d, h = rng.uniform(0.4, 0.6), rng.uniform(0.4, 0.6), rng.uniform(0.5, 0.65)
    else:
        w, d, h = rng.uniform(0.9, 1.8), rng.uniform(0.75, 1.0), rng.uniform(0.72, 0.78)
    top = rng.uniform(0.025, 0.05)
    if kind == "round table":
        r = rng.uniform(0.45, 0.65)
        return Item(
            kind,
            [
                Cylinder((0.0, 0.0), r, h - top, h, wood),
                Cylinder((0.0, 0.0), 0.05, 0.02, h - top, wood, top=False),
                Cylinder((0.0, 0.0), 0.25, 0.0, 0.03, wood),
            ],
        )
    return Item(
        kind, [box(-w / 2, w / 2, -d / 2, d / 2, h - top, h, wood), *legs(w / 2, d / 2, h - top, 0.05, wood)]
    )


def dining_set(
    rng: np.random.Generator, kind: str = "dining table", max_length: float | None = None
) -> Group:
    """A table in the open with chairs around it, facing it; with ``max_length`` a long meeting
    table (up to that length) with office or plain chairs."""
    t = table(rng, kind)
    big = max_length is not None
    if big:
        w, d = min(rng.uniform(2.4, 4.0), max(max_length, 1.6)), rng.uniform(1.0, 1.4)
        t = Item(
            "table",
            [
                box(-w / 2, w / 2, -d / 2, d / 2, 0.72, 0.76, mat(rng, WOODS + LAMINATES, "grain", 0.3)),
                *legs(w / 2, d / 2, 0.72, 0.06, mat(rng, METALS)),
            ],
        )
    lo, hi = t.extent()
    hx, hy = float(hi[0]), float(hi[1])
    items = [t]
    kind_c = choice(rng, ("chair", "office chair")) if big else "chair"
    slots = []
    n_side = max(1, int((2 * hx) // 0.65))
    for k in range(n_side):
        x = -hx + (k + 0.5) * 2 * hx / n_side
        slots += [(x, -hy - 0.2, 0.0), (x, hy + 0.2, np.pi)]
    if not big or rng.random() < 0.5:
        slots += [(-hx - 0.2, 0.0, -np.pi / 2), (hx + 0.2, 0.0, np.pi / 2)]
    for x, y, yaw in slots:
        if rng.random() < 0.8:
            c = chair(rng, kind_c)
            c.pose = (x, y, yaw + rng.normal(0, 0.15))
            items.append(c)
    for _ in range(int(rng.integers(0, 4))):
        items.append(
            small_prop(
                rng, rng.uniform(-hx + 0.15, hx - 0.15), rng.uniform(-hy + 0.15, hy - 0.15), float(hi[2])
            )
        )
    return Group(items, (hx + 0.5, hy + 0.5), False, 0.35, "table")


def desk(rng: np.random.Generator) -> Group:
    """A desk against a wall: top, side panels or a drawer pedestal, monitor and keyboard, and an
    office chair in front."""
    w, d, h = rng.uniform(1.0, 1.8), rng.uniform(0.6, 0.8), rng.uniform(0.72, 0.77)
    m = mat(rng, WOODS + LAMINATES, "grain", 0.3)
    top = 0.03
    parts = [
        box(-w / 2, w / 2, -d / 2, d / 2, h - top, h, m),
        box(-w / 2, -w / 2 + 0.03, -d / 2, d / 2 - 0.05, 0.0, h - top, m),
    ]
    if rng.random() < 0.5:
        parts.append(box(w / 2 - 0.42, w / 2, -d / 2, d / 2 - 0.05, 0.0, h - top, m))
    else:
        parts.append(box(w / 2 - 0.03, w / 2, -d / 2, d / 2 - 0.05, 0.0, h - top, m))
    parts.append(box(-w / 2 + 0.03, w / 2 - 0.03, -d / 2, -d / 2 + 0.02, 0.3, h - top, m))
    items = [Item("desk", parts)]
    dark = mat(rng, METALS[1:2] + ((0.1, 0.1, 0.1),))
    if rng.random() < 0.85:
        mw = rng.uniform(0.45, 0.65)
        items.append(
            Item(
                "monitor",
                [
                    box(-mw / 2, mw / 2, -d / 2 + 0.1, -d / 2 + 0.14, h + 0.1, h + 0.1 + mw * 0.6, dark),
                    box(-0.1, 0.1, -d / 2 + 0.06, -d / 2 + 0.2, h, h + 0.1, dark),
                ],
            )
        )
        items.append(Item("keyboard", [box(-0.22, 0.22, -d / 2 + 0.3, -d / 2 + 0.45, h, h + 0.025, dark)]))
    elif rng.random() < 0.7:
        items.append(Item("laptop", [box(-0.17, 0.17, -0.12, 0.12, h, h + 0.02, dark)]))
    for _ in range(int(rng.integers(0, 3))):
        items.append(
            small_prop(rng, rng.uniform(-w / 2 + 0.1, w / 2 - 0.1), rng.uniform(-d / 2 + 0.1, d / 2 - 0.1), h)
        )
    chair_y = d / 2 + 0.3
    if rng.random() < 0.9:
        c = chair(rng, "office chair" if rng.random() < 0.75 else "chair")
        c.pose = (rng.uniform(-0.15, 0.15), chair_y, np.pi + rng.normal(0, 0.3))
        items.append(c)
    for it in items:
        it.pose = (it.pose[0], it.pose[1] - 0.3, it.pose[2])
    return Group(items, (w / 2, d / 2 + 0.3), True, 0.3, "desk")


# ------------------------------------------------------------------------------ storage


def cabinet(
    rng: np.random.Generator,
    w: float | None = None,
    h: float | None = None,
    d: float | None = None,
    raw: str | None = None,
) -> Item:
    """A cabinet: a box with door gaps and handles."""
    w = w if w is not None else rng.uniform(0.5, 1.4)
    h = h if h is not None else rng.uniform(0.7, 1.2)
    d = d if d is not None else rng.uniform(0.4, 0.6)
    m = mat(rng, WOODS + LAMINATES, "panels", float(w / max(1, round(w / 0.5))))
    handle = mat(rng, METALS)
    parts = [box(-w / 2, w / 2, -d / 2, d / 2, 0.0, h, m)]
    n = max(1, round(w / 0.5))
    for k in range(n):
        x = -w / 2 + (k + 0.5) * w / n + (0.15 if k % 2 == 0 else -0.15) * w / n
        parts.append(box(x - 0.01, x + 0.01, d / 2, d / 2 + 0.02, h * 0.55, h * 0.75, handle))
    return Item(
        raw or choice(rng, ("cabinet", "cabinet", "cabinets", "file cabinet")), parts, hides_floor=True
    )


def bookshelf(rng: np.random.Generator) -> Group:
    """A bookshelf: sides, shelves and back, with rows of books on most shelves."""
    w, h, d = rng.uniform(0.6, 1.2), rng.uniform(1.0, 2.2), rng.uniform(0.28, 0.4)
    m = mat(rng, WOODS + LAMINATES, "grain", 0.3)
    t = 0.02
    n = max(2, int(h // 0.35))
    parts = [
        box(-w / 2, -w / 2 + t, -d / 2, d / 2, 0.0, h, m),
        box(w / 2 - t, w / 2, -d / 2, d / 2, 0.0, h, m),
        box(-w / 2 + t, w / 2 - t, -d / 2, -d / 2 + 0.01, 0.0, h, m),
    ]
    items = []
    for k in range(n + 1):
        z = k * (h - t) / n
        parts.append(box(-w / 2 + t, w / 2 - t, -d / 2 + 0.01, d / 2, z, z + t, m))
        if k < n and rng.random() < 0.75:
            bh = rng.uniform(0.15, min(0.3, (h - t) / n - 0.03))
            x0 = -w / 2 + t + rng.uniform(0, 0.1)
            x1 = w / 2 - t - rng.uniform(0, 0.3)
            if x1 - x0 > 0.1:
                books = Material((0.5, 0.5, 0.5), "books", 0.03, seed=int(rng.integers(1 << 30)))
                items.append(
                    Item(
                        choice(rng, ("books", "book")),
                        [box(x0, x1, -d / 2 + 0.02, d / 2 - 0.04, z + t, z + t + bh, books)],
                    )
                )
    shelf = Item(choice(rng, ("bookshelf", "bookshelves")), parts, hides_floor=True)
    return Group([shelf, *items], (w / 2, d / 2), True, 0.1, "bookshelf")


def wardrobe(rng: np.random.Generator) -> Group:
    w, h, d = rng.uniform(0.8, 1.8), rng.uniform(1.8, 2.3), rng.uniform(0.5, 0.65)
    return single(
        cabinet(rng, w, h, d, choice(rng, ("wardrobe closet", "wardrobe cabinet", "closet"))),
        True,
        "wardrobe",
    )


def dresser(rng: np.random.Generator) -> Group:
    item = cabinet(rng, rng.uniform(0.8, 1.5), rng.uniform(0.75, 1.1), rng.uniform(0.4, 0.55), "dresser")
    group = single(item, True, "dresser")
    if rng.random() < 0.5:
        group.items.append(small_prop(rng, 0.0, 0.0, float(item.extent()[1][2])))
    return group


def refrigerator(rng: np.random.Generator) -> Group:
    """A refrigerator: a tall box (sometimes a short one) with a door split and handles."""
    tall = rng.random() < 0.85
    w, d = rng.uniform(0.6, 0.8), rng.uniform(0.6, 0.75)
    h = rng.uniform(1.7, 1.95) if tall else rng.uniform(0.8, 0.9)
    m = mat(rng, LAMINATES[:3] + METALS, "plain", 0.5)
    handle = mat(rng, METALS)
    split = h * rng.uniform(0.6, 0.72)
    parts = [
        box(-w / 2, w / 2, -d / 2, d / 2, 0.0, split - 0.005, m),
        box(-w / 2, w / 2, -d / 2, d / 2, split + 0.005, h, m),
        box(
            -w / 2 + 0.04,
            -w / 2 + 0.06,
            d / 2,
            d / 2 + 0.04,
            split - 0.4 if tall else 0.5,
            split - 0.05,
            handle,
        ),
    ]
    return single(
        Item("refrigerator" if tall else "mini fridge", parts, hides_floor=True), True, "refrigerator"
    )


def kitchen_run(rng: np.random.Generator, length: float) -> Group:
    """A kitchen counter along a wall: base cabinets, a countertop with a sink, a stove, and wall
    cabinets above."""
    d = rng.uniform(0.58, 0.65)
    h = rng.uniform(0.86, 0.92)
    n = max(1, int(length // 0.6))
    w = n * 0.6
    top_m = mat(rng, LAMINATES + ((0.2, 0.2, 0.2), (0.6, 0.55, 0.5)), choice(rng, ("plain", "grain")), 0.4)
    items = [
        Item(
            choice(rng, ("kitchen counter", "counter")),
            [box(-w / 2, w / 2, -d / 2, d / 2 + 0.02, h - 0.04, h, top_m)],
        )
    ]
    cab_colour = pick(rng, WOODS + LAMINATES)
    sink_slot = int(rng.integers(n))
    for k in range(n):
        x = -w / 2 + (k + 0.5) * 0.6
        c = cabinet(
            rng,
            0.6,
            h - 0.04 - 0.1,
            d - 0.03,
            "kitchen cabinets" if rng.random() < 0.5 else "kitchen cabinet",
        )
        c.parts[0] = shifted(c.parts[0], material=Material(cab_colour, "panels", 0.6, seed=k))
        c = shift_item(c, dz=0.1)
        c.pose = (x, -0.015, 0.0)
        items.append(c)
        if k == sink_slot:
            items.append(sink_basin(rng, x, 0.0, h))
        elif rng.random() < 0.2:
            items.append(
                Item(
                    "stove",
                    [
                        box(
                            x - 0.28,
                            x + 0.28,
                            -d / 2 + 0.03,
                            d / 2 - 0.03,
                            h,
                            h + 0.02,
                            mat(rng, METALS[1:2]),
                        )
                    ],
                )
            )
        elif rng.random() < 0.2:
            items.append(small_prop(rng, x, 0.0, h, ("microwave", "coffee maker", "bottle", "kettle")))
    if rng.random() < 0.7:
        for k in range(n):
            if rng.random() < 0.8:
                x = -w / 2 + (k + 0.5) * 0.6
                c = cabinet(rng, 0.6, 0.7, 0.35, "kitchen cabinet")
                c.parts[0] = shifted(c.parts[0], material=Material(cab_colour, "panels", 0.6, seed=100 + k))
                c = shift_item(c, dy=-d / 2 + 0.175, dz=1.45)
                c.hides_floor = False
                c.pose = (x, 0.0, 0.0)
                items.append(c)
    return Group(items, (w / 2, d / 2 + 0.02), True, 0.8, "counter")


def sink_basin(rng: np.random.Generator, x: float, y: float, h: float) -> Item:
    """A basin sunk into a countertop at height h: rim, inner walls and bottom."""
    w, d, depth = rng.uniform(0.4, 0.6), rng.uniform(0.35, 0.45), rng.uniform(0.15, 0.22)
    m = mat(rng, METALS[:1] + (CERAMIC,), "plain", 0.3)
    t = 0.02
    z0 = h - depth
    parts = [
        box(x - w / 2, x + w / 2, y - d / 2, y - d / 2 + t, z0, h + 0.01, m, ("-z",)),
        box(x - w / 2, x + w / 2, y + d / 2 - t, y + d / 2, z0, h + 0.01, m, ("-z",)),
        box(x - w / 2, x - w / 2 + t, y - d / 2, y + d / 2, z0, h + 0.01, m, ("-z",)),
        box(x + w / 2 - t, x + w / 2, y - d / 2, y + d / 2, z0, h + 0.01, m, ("-z",)),
        box(x - w / 2, x + w / 2, y - d / 2, y + d / 2, z0 - 0.01, z0, m),
        box(x - 0.015, x + 0.015, y - d / 2 - 0.06, y - d / 2 - 0.02, h, h + 0.25, mat(rng, METALS)),
    ]
    return Item("sink", parts)


def vanity(rng: np.random.Generator) -> Group:
    """A bathroom vanity: cabinet, counter top with a sink; a mirror hangs above (added by the room)."""
    w, d, h = rng.uniform(0.6, 1.4), rng.uniform(0.45, 0.55), rng.uniform(0.8, 0.88)
    c = cabinet(rng, w, h - 0.03, d, choice(rng, ("bathroom vanity", "bathroom cabinet", "cabinet")))
    top = Item(
        choice(rng, ("bathroom counter", "counter")),
        [
            box(
                -w / 2,
                w / 2,
                -d / 2,
                d / 2 + 0.02,
                h - 0.03,
                h,
                mat(rng, LAMINATES + ((0.4, 0.4, 0.42),), "plain", 0.3),
            )
        ],
    )
    items = [c, top, sink_basin(rng, 0.0, 0.02, h)]
    return Group(items, (w / 2, d / 2 + 0.02), True, 0.6, "vanity")


def pedestal_sink(rng: np.random.Generator) -> Group:
    m = Material(jitter_color(rng, CERAMIC, 0.02), "plain", 0.3, seed=int(rng.integers(1 << 30)))
    w, d, h = rng.uniform(0.45, 0.6), rng.uniform(0.38, 0.48), rng.uniform(0.8, 0.88)
    parts = [
        Cylinder((0.0, -0.05), 0.1, 0.0, h - 0.15, m, top=False),
        box(-w / 2, w / 2, -d / 2, d / 2, h - 0.15, h - 0.12, m),
        box(-w / 2, w / 2, -d / 2, -d / 2 + 0.03, h - 0.12, h, m),
        box(-w / 2, w / 2, d / 2 - 0.03, d / 2, h - 0.12, h, m),
        box(-w / 2, -w / 2 + 0.03, -d / 2, d / 2, h - 0.12, h, m),
        box(w / 2 - 0.03, w / 2, -d / 2, d / 2, h - 0.12, h, m),
    ]
    return single(Item("sink", parts), True, "sink", 0.4)


# ------------------------------------------------------------------------------ bathroom


def toilet(rng: np.random.Generator) -> Group:
    """A toilet: base, bowl, seat and tank."""
    m = Material(jitter_color(rng, CERAMIC, 0.02), "plain", 0.3, seed=int(rng.integers(1 << 30)))
    seat_h = rng.uniform(0.38, 0.43)
    tank_w = rng.uniform(0.36, 0.45)
    parts = [
        box(-0.12, 0.12, -0.2, 0.15, 0.0, seat_h - 0.12, m),
        Cylinder((0.0, 0.12), rng.uniform(0.17, 0.2), seat_h - 0.14, seat_h - 0.02, m, top=False),
        Cylinder((0.0, 0.12), 0.19, seat_h - 0.02, seat_h, m),
        box(-tank_w / 2, tank_w / 2, -0.35, -0.17, seat_h - 0.05, seat_h + rng.uniform(0.3, 0.4), m),
    ]
    items = [Item("toilet", parts)]
    if rng.random() < 0.4:
        items.append(Item("toilet paper", [Cylinder((tank_w / 2 + 0.12, -0.2), 0.055, 0.6, 0.7, m)]))
    return Group(items, (max(tank_w / 2, 0.2), 0.35), True, 0.4, "toilet")


def bathtub(rng: np.random.Generator, length: float) -> Group:
    """A bathtub (hollow box) with a shower curtain hanging along its open side."""
    w = min(length, rng.uniform(1.5, 1.75))
    d, h = rng.uniform(0.7, 0.8), rng.uniform(0.5, 0.6)
    m = Material(jitter_color(rng, CERAMIC, 0.02), "plain", 0.3, seed=int(rng.integers(1 << 30)))
    t = 0.07
    parts = [
        box(-w / 2, w / 2, d / 2 - t, d / 2, 0.0, h, m),
        box(-w / 2, w / 2, -d / 2, -d / 2 + t, 0.0, h, m),
        box(-w / 2, -w / 2 + t, -d / 2, d / 2, 0.0, h, m),
        box(w / 2 - t, w / 2, -d / 2, d / 2, 0.0, h, m),
        box(-w / 2 + t, w / 2 - t, -d / 2 + t, d / 2 - t, 0.0, 0.1, m),
    ]
    items = [Item("bathtub", parts, hides_floor=True)]
    items.append(
        curtain_item(
            rng,
            "shower curtain",
            -w / 2,
            -w / 2 + w * rng.uniform(0.35, 1.0),
            d / 2 + 0.01,
            h + 0.05,
            rng.uniform(1.85, 2.0),
        )
    )
    return Group(items, (w / 2, d / 2 + 0.06), True, 0.5, "bathtub")


def shower(rng: np.random.Generator) -> Group:
    """A walk-in shower: a tray on the floor ('shower floor', annotated as floor) and a shower
    curtain along its open side."""
    w, d = rng.uniform(0.8, 1.0), rng.uniform(0.8, 1.0)
    m = Material(jitter_color(rng, CERAMIC, 0.02), "tiles", 0.1, (0.6, 0.6, 0.6), int(rng.integers(1 << 30)))
    tray = Item("shower floor", [box(-w / 2, w / 2, -d / 2, d / 2, 0.0, 0.05, m)], hides_floor=True)
    curtain = curtain_item(
        rng, "shower curtain", -w / 2, -w / 2 + w * rng.uniform(0.5, 1.0), d / 2, 0.1, rng.uniform(1.85, 2.0)
    )
    return Group([tray, curtain], (w / 2, d / 2 + 0.06), True, 0.4, "shower")


# ------------------------------------------------------------------------------ curtains, wall items


def curtain_item(
    rng: np.random.Generator, raw: str, x0: float, x1: float, y: float, z0: float, z1: float
) -> Item:
    """A curtain (or shower curtain, identical in shape and colour): a folded sheet."""
    m = mat(
        rng,
        FABRICS + ((0.9, 0.9, 0.85),),
        choice(rng, ("plain", "stripes", "checks")),
        rng.uniform(0.08, 0.25),
        accent=pick(rng, FABRICS),
    )
    amp = rng.uniform(0.02, 0.05)
    return Item(raw, [Sheet(x0, x1, z0, z1, y + amp, amp, rng.uniform(0.12, 0.25), m)])


def picture(rng: np.random.Generator) -> Item:
    """A picture or poster: a thin box flush with the wall (1-2 cm), with a print."""
    w, h = rng.uniform(0.3, 1.2), rng.uniform(0.3, 0.9)
    t = rng.uniform(0.008, 0.015)
    m = Material(
        jitter_color(rng, (rng.uniform(0.2, 0.9),) * 3, 0.3),
        "print",
        float(max(w, h)),
        seed=int(rng.integers(1 << 30)),
    )
    return Item(
        choice(rng, ("picture", "picture", "poster", "painting")), [box(-w / 2, w / 2, 0.0, t, 0.0, h, m)]
    )


def whiteboard(rng: np.random.Generator) -> Item:
    w, h = rng.uniform(1.2, 2.4), rng.uniform(0.9, 1.2)
    m = Material(jitter_color(rng, (0.95, 0.95, 0.95), 0.02), "plain", 0.5)
    frame = mat(rng, METALS)
    return Item(
        "whiteboard",
        [box(-w / 2, w / 2, 0.0, 0.015, 0.0, h, m), box(-w / 2, w / 2, 0.0, 0.07, -0.03, 0.0, frame)],
    )


def mirror(rng: np.random.Generator) -> Item:
    w, h = rng.uniform(0.5, 0.9), rng.uniform(0.6, 0.9)
    return Item(
        "mirror",
        [box(-w / 2, w / 2, 0.0, 0.01, 0.0, h, Material((0.6, 0.65, 0.68), "glass", h, (0.85, 0.88, 0.9)))],
    )


def tv(rng: np.random.Generator) -> Item:
    w = rng.uniform(0.8, 1.4)
    return Item("tv", [box(-w / 2, w / 2, 0.0, 0.05, 0.0, w * 0.58, mat(rng, ((0.08, 0.08, 0.09),)))])


def towel(rng: np.random.Generator) -> Item:
    m = mat(rng, FABRICS + ((0.95, 0.95, 0.95),), "stripes", 0.1)
    w = rng.uniform(0.3, 0.6)
    return Item(
        choice(rng, ("towel", "towels")), [box(-w / 2, w / 2, 0.0, 0.03, 0.0, rng.uniform(0.4, 0.7), m)]
    )


def radiator(rng: np.random.Generator, w: float) -> Item:
    m = Material(jitter_color(rng, (0.92, 0.92, 0.9), 0.02), "panels", 0.06)
    return Item("radiator", [box(-w / 2, w / 2, 0.0, 0.1, 0.15, 0.15 + rng.uniform(0.45, 0.6), m)])


# ------------------------------------------------------------------------------ other furniture, props


def other_furniture(rng: np.random.Generator, kind: str | None = None) -> Group:
    """Benchmark class 'otherfurniture': trash cans, ottomans, benches, tv stands, washing machines."""
    kind = kind or choice(rng, ("trash can", "ottoman", "bench", "tv stand", "trash can", "stand"))
    if kind in ("trash can", "trash bin", "recycling bin"):
        r = rng.uniform(0.13, 0.2)
        item = Item(kind, [Cylinder((0.0, 0.0), r, 0.0, rng.uniform(0.3, 0.6), mat(rng, METALS + LAMINATES))])
        return single(item, rng.random() < 0.6, kind, 0.05)
    if kind == "ottoman":
        s = rng.uniform(0.4, 0.6)
        return single(
            Item(
                kind,
                [box(-s / 2, s / 2, -s / 2, s / 2, 0.0, rng.uniform(0.35, 0.45), mat(rng, FABRICS))],
                hides_floor=True,
            ),
            False,
            kind,
            0.3,
        )
    if kind == "bench":
        w = rng.uniform(1.0, 1.6)
        m = mat(rng, WOODS, "grain", 0.3)
        return single(
            Item(kind, [box(-w / 2, w / 2, -0.18, 0.18, 0.4, 0.45, m), *legs(w / 2, 0.18, 0.4, 0.05, m)]),
            True,
            kind,
            0.3,
        )
    if kind == "washing machine":
        return single(
            Item(
                kind,
                [
                    box(-0.3, 0.3, -0.3, 0.3, 0.0, 0.85, mat(rng, LAMINATES[:1])),
                    Cylinder((0.0, 0.3), 0.16, 0.0, 0.01, mat(rng, METALS[1:2])),
                ],
                hides_floor=True,
            ),
            True,
            kind,
            0.6,
        )
    w = rng.uniform(0.8, 1.8)
    h = rng.uniform(0.45, 0.65) if kind == "tv stand" else rng.uniform(0.6, 0.9)
    item = Item(
        kind,
        [box(-w / 2, w / 2, -0.22, 0.22, 0.0, h, mat(rng, WOODS + LAMINATES, "panels", w / 2))],
        hides_floor=True,
    )
    group = single(item, True, kind, 0.4)
    if kind == "tv stand":
        group.items.append(shift_item(tv(rng), dy=-0.1, dz=h))
    return group


#: What stands on tables, desks, counters and shelves (None-labelled "object"s stay unannotated).
PROPS = (
    "object",
    "object",
    "box",
    "bottle",
    "plant",
    "laptop",
    "bag",
    "cup",
    "telephone",
    "books",
    "books",
    "paper",
    "lamp",
    "basket",
)


def small_prop(
    rng: np.random.Generator, x: float, y: float, z: float, kinds: tuple[str, ...] = PROPS
) -> Item:
    """A small prop standing at (x, y) on a surface at height z; most 'object' ones stay unannotated."""
    kind = choice(rng, kinds)
    m = mat(rng, FABRICS + WOODS + LAMINATES + METALS)
    if kind in ("bottle", "cup", "kettle"):
        r, h = (0.04, 0.25) if kind == "bottle" else (0.045, 0.1) if kind == "cup" else (0.08, 0.22)
        return Item(kind, [Cylinder((x, y), r, z, z + h, m)])
    if kind == "plant":
        green = mat(rng, ((0.25, 0.36, 0.2), (0.32, 0.4, 0.25)), "carpet", 0.04)
        return Item(
            kind,
            [
                Cylinder((x, y), 0.08, z, z + 0.15, m),
                box(x - 0.14, x + 0.14, y - 0.14, y + 0.14, z + 0.15, z + 0.45, green, (), 0.12, -0.05),
            ],
        )
    if kind == "lamp":
        return lamp(rng, z, (x, y))
    if kind == "books":
        books = Material((0.5, 0.5, 0.5), "books", 0.03, seed=int(rng.integers(1 << 30)))
        w, h = rng.uniform(0.15, 0.4), rng.uniform(0.04, 0.25)
        return Item(
            choice(rng, ("books", "book")), [box(x - w / 2, x + w / 2, y - 0.12, y + 0.12, z, z + h, books)]
        )
    if kind == "paper":
        return Item(
            choice(rng, ("paper", "papers")),
            [box(x - 0.15, x + 0.15, y - 0.11, y + 0.11, z, z + 0.01, mat(rng, LAMINATES[:1]))],
        )
    sx, sy, sz = rng.uniform(0.1, 0.45), rng.uniform(0.1, 0.35), rng.uniform(0.05, 0.4)
    if kind == "microwave":
        sx, sy, sz = 0.5, 0.35, 0.3
    raw = None if kind == "object" and rng.random() < 0.8 else kind
    if kind in ("bag", "backpack"):
        return Item(
            raw,
            [
                box(
                    x - sx / 2,
                    x + sx / 2,
                    y - sy / 2,
                    y + sy / 2,
                    z,
                    z + sz,
                    mat(rng, FABRICS, "fabric", 0.1),
                    (),
                    min(sx, sy) * 0.3,
                    -0.02,
                )
            ],
        )
    return Item(raw, [box(x - sx / 2, x + sx / 2, y - sy / 2, y + sy / 2, z, z + sz, m, (), 0.006)])


def floor_clutter(rng: np.random.Generator) -> Group:
    """Things on the floor: boxes (sometimes stacked), bags, clothes, baskets, plants, a floor lamp;
    some stay unannotated."""
    kind = choice(
        rng, ("box", "box", "object", "bag", "backpack", "object", "clothes", "basket", "plant", "lamp")
    )
    if kind == "clothes":
        return single(
            clothes(rng, 0.0, 0.0, 0.0, rng.uniform(0.3, 0.7), rng.uniform(0.3, 0.6)), False, "clutter", 0.05
        )
    if kind == "lamp":
        return single(floor_lamp(rng), rng.random() < 0.7, "lamp", 0.1)
    items = [small_prop(rng, 0.0, 0.0, 0.0, (kind,))]
    if kind == "box":
        items[0] = Item(choice(rng, ("box", "boxes", "storage box")), items[0].parts)
        z = float(items[0].extent()[1][2])
        for _ in range(int(rng.integers(0, 3))):
            item = small_prop(rng, rng.normal(0, 0.03), rng.normal(0, 0.03), z, ("box",))
            items.append(Item("box", item.parts))
            z = float(item.extent()[1][2])
    return items_group(items, rng.random() < 0.6, "clutter", 0.05)


def floor_lamp(rng: np.random.Generator) -> Item:
    """A floor lamp: base, pole and a shade at 1.3-1.7 m."""
    base = mat(rng, METALS + WOODS[:2])
    shade = mat(rng, ((0.9, 0.87, 0.78), (0.85, 0.82, 0.74), (0.3, 0.3, 0.3)), "fabric", 0.1)
    top = rng.uniform(1.3, 1.7)
    r = rng.uniform(0.15, 0.25)
    return Item(
        "lamp",
        [
            Cylinder((0.0, 0.0), 0.14, 0.0, 0.03, base),
            Cylinder((0.0, 0.0), 0.015, 0.03, top - 0.1, base, top=False),
            Cylinder((0.0, 0.0), r, top - 0.3, top, shade),
        ],
    )


def shelf_unit(rng: np.random.Generator) -> Group:
    """Open shelving (nyu40 'shelves'): uprights and boards holding boxes, books and objects."""
    w, h, d = rng.uniform(0.7, 1.8), rng.uniform(0.9, 2.0), rng.uniform(0.3, 0.5)
    m = mat(rng, METALS + WOODS + LAMINATES[:1], "plain", 0.3)
    n = max(2, int(h // 0.4))
    parts = [box(x, x + 0.03, -d / 2, d / 2, 0.0, h, m) for x in (-w / 2, w / 2 - 0.03)]
    items = []
    for k in range(n + 1):
        z = 0.05 + k * (h - 0.08) / n
        parts.append(box(-w / 2 + 0.03, w / 2 - 0.03, -d / 2, d / 2, z, z + 0.025, m))
        if k < n:
            x = -w / 2 + 0.1
            while x < w / 2 - 0.2 and rng.random() < 0.8:
                item = small_prop(
                    rng,
                    x + 0.1,
                    rng.uniform(-0.05, 0.05),
                    z + 0.025,
                    ("box", "books", "object", "basket", "bottle"),
                )
                items.append(item)
                x += float(item.extent()[1][0] - item.extent()[0][0]) + rng.uniform(0.02, 0.2)
    shelf = Item(choice(rng, ("shelf", "shelf", "organizer shelf")), parts, hides_floor=True)
    return Group([shelf, *items], (w / 2, d / 2), True, 0.1, "shelves")


def wall_shelf(rng: np.random.Generator) -> Item:
    """A board on brackets on the wall, built from z = 0 (hung by the room); things on it are not
    separate instances (annotators often took them with the shelf)."""
    w, d = rng.uniform(0.6, 1.5), rng.uniform(0.2, 0.3)
    m = mat(rng, WOODS + LAMINATES[:1], "grain", 0.3)
    parts = [box(-w / 2, w / 2, 0.0, d, 0.0, 0.025, m)]
    for x in np.arange(-w / 2 + 0.05, w / 2 - 0.1, rng.uniform(0.1, 0.3)):
        h = rng.uniform(0.08, 0.3)
        parts.append(
            box(
                x,
                x + rng.uniform(0.05, 0.2),
                0.03,
                d - 0.03,
                0.025,
                0.025 + h,
                mat(rng, FABRICS + WOODS + LAMINATES),
            )
        )
    return Item("shelf", parts)


def column(rng: np.random.Generator, height: float) -> Item:
    """A column or a boxed-in pipe against the wall (nyu40 'otherstructure')."""
    w, d = rng.uniform(0.2, 0.6), rng.uniform(0.15, 0.5)
    return Item(
        choice(rng, ("column", "pillar", "pipes")),
        [box(-w / 2, w / 2, -d / 2, d / 2, 0.0, height, mat(rng, LAMINATES[:1]))],
    )


def rug(rng: np.random.Generator, w: float, d: float) -> Group:
    m = mat(
        rng,
        FABRICS,
        choice(rng, ("stripes", "checks", "plain")),
        rng.uniform(0.1, 0.4),
        accent=pick(rng, FABRICS),
    )
    return Group(
        [Item("mat", [box(-w / 2, w / 2, -d / 2, d / 2, 0.0, 0.012, m)], hides_floor=True)],
        (w / 2, d / 2),
        False,
        0.0,
        "rug",
    )
