"""One generated scene: a furnished room as modelled (the source of its ground truth), its
simulated scan and reconstruction (the scene's mesh, :mod:`jpseg.synth.scan`), the annotation of
that reconstruction (over-segmentation, instances, nyu40 labels), its axis alignment and its
camera trajectory.

The modelled room is meshed on grids (the shell coarser than the objects), cut where an operator
never scans (holes, wall tops and stretches, a ceiling seen in part, the floor under furniture),
bent by a smooth warp and lit (``lighting``). ScanNet's annotators labelled the segments of the
reconstruction's over-segmentation; here each segment takes the object that most of its vertices
lie on in the modelled room (a segment mostly far from it stays unannotated), and a share of the
segments is left out, as annotators missed some.

The room is built in its aligned frame and stored rotated about z and shifted, as real scans
are, and scanned there; ``axis_alignment`` maps stored coordinates back to the aligned frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import cv2
import numpy as np

from jpseg.io.scannet import label_map
from jpseg.segments import over_segmentation
from jpseg.synth.appearance import Material, albedo
from jpseg.synth.furniture import FABRICS, LAMINATES, WOODS, mat
from jpseg.synth.layout import Footprint, Room
from jpseg.synth.lighting import bake, scene_lights
from jpseg.synth.meshing import Chunk, breakpoints, holes, plane, weld
from jpseg.synth.parts import Box, Cylinder, Item, compose, mesh_item, rotation
from jpseg.synth.rooms import SCENE_TYPES, build_room
from jpseg.synth.scan import DEPTH_INTRINSIC, Model, Sensor, model_instance, reconstruct, voxel_for
from jpseg.synth.trajectory import scan_trajectory

#: Grid spacing range (m): triangle edges of 2-4 cm, the density of ``vh_clean_2``.
SPACING = (0.0185, 0.025)
#: ``vh_clean_2`` is decimated: large flat walls and floors keep fewer vertices per m^2 than objects.
SHELL_COARSER = 1.25
MAX_VERTICES = 400_000
#: Wall paints: white, off-white, cream, beige, sage, light blue, greige, pale yellow, terracotta.
WALL_PAINTS = (
    (0.93, 0.92, 0.88),
    (0.88, 0.88, 0.9),
    (0.9, 0.84, 0.72),
    (0.84, 0.76, 0.62),
    (0.76, 0.82, 0.72),
    (0.72, 0.8, 0.88),
    (0.78, 0.75, 0.7),
    (0.92, 0.86, 0.6),
    (0.8, 0.6, 0.48),
)


@dataclass
class ModelledRoom:
    """A furnished room as modelled, in the stored frame: what the sensor sees (``model``), the
    instance of every modelled vertex (an index into ``instances``, raw labels, None for
    unannotated props), the true camera-to-world poses of the scan, the axis alignment and the
    grid spacing it was meshed at."""

    model: Model
    instance: np.ndarray
    instances: list[str | None]
    poses: np.ndarray
    axis_alignment: np.ndarray
    spacing: float

    @property
    def labels(self) -> np.ndarray:
        """The nyu40 id of every modelled vertex (0 for unannotated props)."""
        lmap = label_map()
        ids = np.array([0 if raw is None else lmap[raw] for raw in self.instances], np.int32)
        return ids[self.instance]


@dataclass
class SynthScene:
    """A generated scene, in the stored (unaligned) frame: the reconstruction of its simulated scan
    (vertices, faces, colours), its annotation, the poses it was fused with (the tracker's
    drifting estimates) and the modelled room it is a scan of."""

    scene_id: str
    kind: str
    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    labels: np.ndarray
    segments: np.ndarray
    groups: list[tuple[str, list[int]]]
    axis_alignment: np.ndarray
    poses: np.ndarray
    room: ModelledRoom
    sensor_seed: int
    fused: int  # frames fused
    seconds: dict[str, float]  # time spent modelling, scanning (by step) and annotating

    @property
    def scene_type(self) -> str:
        return SCENE_TYPES[self.kind]

    def sensor(self) -> Sensor:
        """The sensor of this scene's scan (the same frames as were fused)."""
        return Sensor(self.room.model, self.sensor_seed)


def model_room(
    kind: str, rng: np.random.Generator, spacing: float | None = None, frames: int | None = None
) -> ModelledRoom:
    """Model a furnished room of type ``kind`` and its scan trajectory. ``spacing`` overrides the
    mesh grid spacing (a coarse spacing makes tiny test scenes); ``frames`` overrides the
    trajectory length."""
    room = build_room(rng, kind)
    placements = _placements(room)
    natural = max(
        float(rng.uniform(*SPACING)), float(np.sqrt(_surface_area(room, placements) / (MAX_VERTICES * 0.92)))
    )
    spacing = natural if spacing is None else spacing  # an override changes the density, not the room
    instances: list[str | None] = []
    chunks: list[Chunk] = []
    _mesh_shell(room, placements, spacing * SHELL_COARSER, rng, instances, chunks)
    part = len(chunks)
    for item, pose, back in placements:
        inst = len(instances)
        instances.append(item.raw)
        new = mesh_item(item, pose, spacing, inst, part, back)
        chunks += new
        part += len(item.parts)
    poses = scan_trajectory(room, room.footprints, rng, frames)
    mesh = weld(chunks)
    points = _warp(mesh.vertices, rng)
    lights = scene_lights(rng, room.size, room.height, _windows(room), _lamps(placements))
    albedo = _recolour(mesh.albedo, mesh.instance, instances, rng)
    colors = bake(points, mesh.normals, mesh.faces, albedo, mesh.instance, lights, rng)
    # the room is stored rotated about z and shifted, as real scans are; it is scanned there
    centre = np.array([room.width / 2, room.depth / 2, 0.0])
    alignment = _random_alignment(rng)
    stored_from_aligned = np.linalg.inv(alignment)
    vertices = (points - centre) @ stored_from_aligned[:3, :3].T + stored_from_aligned[:3, 3]
    poses[:, :3, 3] -= centre
    valid = np.isfinite(poses).all(axis=(1, 2))
    poses[valid] = stored_from_aligned[None] @ poses[valid]
    model = Model(vertices, mesh.faces, colors, mesh.glass[mesh.faces].all(axis=1))
    return ModelledRoom(model, mesh.instance, instances, poses, alignment, spacing)


def generate_scene(
    scene_id: str,
    kind: str,
    rng: np.random.Generator,
    spacing: float | None = None,
    frames: int | None = None,
) -> SynthScene:
    """Generate one scene of room type ``kind``: model the room (:func:`model_room`), scan it and
    annotate the reconstruction as ScanNet's annotators did, by segments."""
    t0 = time.perf_counter()
    room = model_room(kind, rng, spacing, frames)
    seconds = {"modelling": time.perf_counter() - t0}
    seed = int(rng.integers(1 << 31))
    scan = reconstruct(Sensor(room.model, seed), room.poses, DEPTH_INTRINSIC, room.spacing, MAX_VERTICES, rng)
    t0 = time.perf_counter()
    instance = model_instance(room.model, room.instance, scan.vertices, voxel_for(room.spacing))
    segments = over_segmentation(scan.vertices, scan.faces, scan.normals)
    labels, groups = _annotate(room.instances, instance, segments, rng)
    seconds |= scan.seconds | {"annotation": time.perf_counter() - t0}
    return SynthScene(
        scene_id,
        kind,
        scan.vertices.astype(np.float32),
        scan.faces,
        scan.colors,
        labels,
        segments,
        groups,
        room.axis_alignment,
        scan.poses,
        room,
        seed,
        scan.fused,
        seconds,
    )


# ------------------------------------------------------------------------------------ placement


def _placements(room: Room) -> list[tuple[Item, tuple[float, float, float], float | None]]:
    """Every item with its world pose and the local y of the wall behind it (None when free)."""
    out = []
    for placed in room.placed:
        g = placed.group
        for item in g.items:
            pose = compose(placed.pose, item.pose)
            back = None
            if placed.wall is not None and abs(item.pose[2]) < 0.1:
                back = -g.half[1] - item.pose[1]
            out.append((item, pose, back))
    for item, pose, _ in room.wall_items:
        out.append((item, pose, float(item.extent()[0][1])))
    return out


def _windows(room: Room) -> list[tuple[np.ndarray, np.ndarray, float]]:
    """Every window's centre, the inward normal of its wall, and its area."""
    out = []
    for wall in room.walls:
        for o in wall.openings:
            if o.kind == "window":
                c = wall.point((o.t0 + o.t1) / 2)
                out.append(
                    (
                        np.array([c[0], c[1], (o.z0 + o.z1) / 2]),
                        np.array([*wall.normal, 0.0]),
                        (o.t1 - o.t0) * (o.z1 - o.z0),
                    )
                )
    return out


def _lamps(placements) -> list[np.ndarray]:
    """The shade centre of every lamp in the room (lamps are lit)."""
    out = []
    for item, pose, _ in placements:
        if item.raw in ("lamp", "table lamp"):
            lo, hi = item.extent()
            c = rotation(pose[2]) @ np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[2] - 0.1])
            out.append(c + np.array([pose[0], pose[1], 0.0]))
    return out


def _surface_area(room: Room, placements) -> float:
    """Approximate meshed area (m^2), to pick a grid spacing that bounds the vertex count."""
    perimeter = sum(w.length for w in room.walls)
    floor = room.width * room.depth - (
        0 if room.notch is None else (room.notch[2] - room.notch[0]) * (room.notch[3] - room.notch[1])
    )
    area = (floor * 1.6 + perimeter * room.height) / SHELL_COARSER**2
    for item, _, _ in placements:
        for p in item.parts:
            if isinstance(p, Box):
                s = np.subtract(p.hi, p.lo)
                area += s[0] * s[1] + 2 * s[2] * (s[0] + s[1])
            elif isinstance(p, Cylinder):
                area += 2 * np.pi * p.radius * (p.z1 - p.z0) + np.pi * p.radius**2
            else:
                area += (p.x1 - p.x0) * (p.z1 - p.z0) * 1.1
    return float(area)


# ------------------------------------------------------------------------------------ room shell


def _floor_hiders(placements) -> list[Footprint]:
    """Where furniture stands on the floor (the floor under it is never scanned): the footprint of
    every box part of a floor-hiding item that reaches down to the floor (an L-shaped sofa hides an L)."""
    out = []
    for item, pose, _ in placements:
        if not item.hides_floor:
            continue
        for part in item.parts:
            if not isinstance(part, Box) or part.lo[2] > 0.1:
                continue
            lo, hi = np.asarray(part.lo), np.asarray(part.hi)
            c = rotation(pose[2])[:2, :2] @ ((lo[:2] + hi[:2]) / 2) + np.array(pose[:2])
            out.append(Footprint(c, (hi[:2] - lo[:2]) / 2, pose[2]))
    return out


def _mesh_shell(
    room: Room,
    placements,
    spacing: float,
    rng: np.random.Generator,
    instances: list[str | None],
    chunks: list[Chunk],
) -> None:
    """Floor, walls and (sometimes, partly) the ceiling, with openings, holes and hidden regions."""
    w, d, h = room.width, room.depth, room.height
    notch_cuts = () if room.notch is None else room.notch
    us = breakpoints(w, spacing, notch_cuts[0::2])
    vs = breakpoints(d, spacing, notch_cuts[1::2])
    hiders = _floor_hiders(placements)
    floor_holes = holes(rng, w, d, 0.15)
    # sometimes the operator never got to one stretch of wall: it and the floor before it are missing
    unscanned, reach, stretch = -1, 0.0, (0.0, 0.0)
    if rng.random() < 0.3:
        unscanned = int(rng.integers(len(room.walls)))
        start = rng.uniform(0.0, room.walls[unscanned].length * 0.6)
        stretch, reach = (start, start + rng.uniform(1.0, 3.0)), float(rng.uniform(0.3, 1.0))

    def floor_keep(uv: np.ndarray) -> np.ndarray:
        ok = room.floor_contains(uv) & floor_holes(uv)
        for fp in hiders:
            r = float(np.linalg.norm(fp.half))
            near = np.flatnonzero(
                (np.abs(uv[:, 0] - fp.centre[0]) < r) & (np.abs(uv[:, 1] - fp.centre[1]) < r)
            )
            ok[near[fp.contains(uv[near], 0.04)]] = False
        if unscanned >= 0:
            wall = room.walls[unscanned]
            t, off = (uv - wall.p0) @ wall.direction, (uv - wall.p0) @ wall.normal
            ok &= ~((t > stretch[0]) & (t < stretch[1]) & (off < reach))
        return ok

    floor_m = mat(
        rng,
        WOODS + LAMINATES[1:3] + FABRICS[:1],
        rng.choice(["grain", "tiles", "plain"]),
        float(rng.uniform(0.2, 0.6)),
    )
    if room.kind == "bathroom":
        floor_m = mat(
            rng,
            LAMINATES + ((0.6, 0.62, 0.65),),
            "tiles",
            float(rng.uniform(0.1, 0.3)),
            accent=(0.5, 0.5, 0.5),
        )
    _add(
        chunks,
        instances,
        "floor",
        plane(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), us, vs, floor_keep),
        floor_m,
    )
    wall_colour = mat(rng, WALL_PAINTS)
    bath_tiles = room.kind == "bathroom" and rng.random() < 0.6
    for wi, wall in enumerate(room.walls):
        length = wall.length
        tc = [v for o in wall.openings for v in (o.t0, o.t1)]
        zc = [v for o in wall.openings for v in (o.z0, o.z1)]
        wall_us = breakpoints(length, spacing, tc)
        wall_vs = breakpoints(h, spacing, zc)
        wall_holes = holes(rng, length, h, 0.12)
        rects = [(o.t0, o.t1, o.z0, o.z1) for o in wall.openings] + wall.hidden
        if wi == unscanned:
            rects.append((stretch[0], stretch[1], -1.0, h + 1.0))
        # the top of a wall is often left unscanned: an uneven upper edge
        top = (
            rng.uniform(1.2, h - 0.1),
            rng.uniform(0.05, 0.3),
            rng.uniform(1, 4),
            rng.uniform(0, 2 * np.pi),
        )
        if rng.random() < 0.15:
            top = (h + 1.0, 0.0, 1.0, 0.0)

        def keep(uv: np.ndarray, rects=rects, wall_holes=wall_holes, top=top) -> np.ndarray:
            ok = wall_holes(uv) & (uv[:, 1] < top[0] + top[1] * np.sin(top[2] * uv[:, 0] + top[3]))
            for a, b, c, e in rects:
                ok &= ~((uv[:, 0] > a) & (uv[:, 0] < b) & (uv[:, 1] > c) & (uv[:, 1] < e))
            return ok

        origin = np.array([wall.p0[0], wall.p0[1], 0.0])
        eu = np.array([wall.direction[0], wall.direction[1], 0.0])
        m = (
            Material(wall_colour.color, "tiles", 0.2, (0.6, 0.6, 0.6), wall_colour.seed)
            if bath_tiles
            else wall_colour
        )
        _add(
            chunks,
            instances,
            "wall",
            plane(origin, eu, np.array([0, 0, 1.0]), wall_us, wall_vs, keep, flip=True),
            m,
        )
    if rng.random() < 0.6:  # the ceiling: scanned in part, if at all
        blobs = holes(rng, w, d, 0.8, (0.1, 0.4))
        cut = rng.uniform(0.2, 0.8)
        axis = int(rng.integers(2))

        def ceiling_keep(uv: np.ndarray) -> np.ndarray:
            extent = w if axis == 0 else d
            return room.floor_contains(uv) & blobs(uv) & (uv[:, axis] > cut * extent)

        surface = plane(
            np.array([0.0, 0.0, h]),
            np.array([1.0, 0, 0]),
            np.array([0, 1.0, 0]),
            us,
            vs,
            ceiling_keep,
            flip=True,
        )
        _add(chunks, instances, "ceiling", surface, mat(rng, ((0.95, 0.95, 0.94), (0.9, 0.9, 0.88))))


def _add(chunks: list[Chunk], instances: list[str | None], raw: str, surface, material: Material) -> None:
    if surface is None:
        return
    instances.append(raw)
    chunks.append(
        Chunk(surface, 0, len(instances) - 1, albedo(material, surface.uv))
    )  # one part: welded seams


# ------------------------------------------------------------------------------ scan imperfections


def _warp(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Modelled rooms are not straight either, nor do fused ones keep them straight: a smooth
    displacement field bends floors, walls and furniture alike by 0.5-1.5 cm over metres and by 1-2 cm
    over decimetres (real walls: 9 mm RMS off a plane over 25 cm), so what touches keeps
    touching; the fusion adds the millimetres of roughness."""
    out = points.copy()
    for wavelength, amplitude in ((2.0, (0.005, 0.015)), (0.6, (0.01, 0.02))):
        k = rng.normal(0, 1, (3, 2, 3)) * 2 * np.pi / wavelength
        ph = rng.uniform(0, 2 * np.pi, (3, 2))
        field = np.stack(
            [np.sin(points @ k[a, 0] + ph[a, 0]) * np.cos(points @ k[a, 1] + ph[a, 1]) for a in range(3)], 1
        )
        out += rng.uniform(*amplitude) * field
    return out


def _recolour(
    albedo: np.ndarray, instance: np.ndarray, instances: list[str | None], rng: np.random.Generator
) -> np.ndarray:
    """A fifth of the objects (a tenth of walls, floors and ceilings, in muted colours) in a colour
    of any hue, saturation and value, their texture kept: real rooms hold objects of every colour (black
    office chairs, red sofas, green walls), so the 2D network learns shapes, not palettes."""
    out = albedo.copy()
    luma = albedo @ np.array([0.299, 0.587, 0.114])
    order = np.argsort(instance, kind="stable")
    bounds = np.searchsorted(instance[order], np.arange(len(instances) + 1))
    for inst, raw in enumerate(instances):
        shell = raw in ("wall", "floor", "ceiling")
        members = order[bounds[inst] : bounds[inst + 1]]
        if not len(members) or rng.random() >= (0.1 if shell else 0.2):
            continue
        saturation = rng.uniform(0.05, 0.35 if shell else 0.75)  # paint and flooring stay muted
        hsv = np.array([[[rng.uniform(0, 180), saturation * 255, rng.uniform(0.06, 0.9) * 255]]])
        base = cv2.cvtColor(hsv.astype(np.uint8), cv2.COLOR_HSV2RGB)[0, 0] / 255.0
        pattern = luma[members] / max(float(luma[members].mean()), 1e-6)
        out[members] = np.clip(base[None, :] * pattern[:, None], 0.0, 1.0)
    return out


def _annotate(
    instances: list[str | None], vertex_instance: np.ndarray, segments: np.ndarray, rng: np.random.Generator
) -> tuple[np.ndarray, list[tuple[str, list[int]]]]:
    """nyu40 label per vertex and the annotated instances (raw label, segment ids).

    Each segment belongs to the instance most of its vertices lie on (``vertex_instance``, -1 for
    a vertex far from every modelled surface: a segment mostly of those stays unannotated).
    Unannotated props stay out; annotators also miss a few segments (more of walls and floors).
    """
    lmap = label_map()
    seg_ids, index = np.unique(segments, return_inverse=True)
    seg_instance = _majority(index, vertex_instance, len(seg_ids))
    structural = np.array([raw in ("wall", "floor") for raw in instances] + [False])
    miss = np.where(structural[seg_instance], 0.09, 0.05)
    annotated = (rng.random(len(seg_ids)) >= miss) & (seg_instance >= 0)
    seg_label = np.zeros(len(seg_ids), np.int32)
    groups = []
    order = np.argsort(seg_instance, kind="stable")
    bounds = np.searchsorted(seg_instance[order], np.arange(len(instances) + 1))
    for inst, raw in enumerate(instances):
        if raw is None:
            continue
        members = order[bounds[inst] : bounds[inst + 1]]
        members = members[annotated[members]]
        if not len(members):
            continue
        seg_label[members] = lmap[raw]
        groups.append((raw, [int(s) for s in seg_ids[members]]))
    labels = seg_label[np.searchsorted(seg_ids, segments)]
    return labels, groups


def _majority(group: np.ndarray, values: np.ndarray, groups: int) -> np.ndarray:
    """Per group 0..groups-1, its most frequent value (the lowest on a tie); values are >= -1."""
    pairs, count = np.unique(np.stack([group, values], 1), axis=0, return_counts=True)
    order = np.lexsort((pairs[:, 1], -count, pairs[:, 0]))  # by group, then most frequent, lowest
    pairs = pairs[order]
    first = np.concatenate([[True], pairs[1:, 0] != pairs[:-1, 0]])
    out = np.full(groups, -1, np.int64)
    out[pairs[first, 0]] = pairs[first, 1]
    return out


def _random_alignment(rng: np.random.Generator) -> np.ndarray:
    """A stored->aligned transform: rotation about z and a shift, rounded as ScanNet prints it."""
    a = np.eye(4)
    a[:3, :3] = rotation(float(rng.uniform(0, 2 * np.pi)))
    a[:3, 3] = [rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-0.3, 0.3)]
    return np.round(a, 6)
