"""What several test modules and the benchmarks share: tiny scenes written in the real formats, a
tiny joint network, and the slow, plain references the fast code is checked (and timed) against.

The benchmarks import the references from here (``sys.path`` holds ``tests/`` for them), so that
what a benchmark compares with is what the tests check.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from plyfile import PlyData, PlyElement

from jpseg.classes import VALID_CLASS_IDS
from jpseg.image.accumulate import NORM_EPS
from jpseg.io.mesh import ply_fields, write_labelled_ply, write_ply
from jpseg.io.scannet import MESH_SUFFIX
from jpseg.points import ops
from jpseg.points.network import JointNetConfig, LevelConfig, preset

WALL, FLOOR, CHAIR, TABLE = 1, 2, 5, 7

# -- scenes ----------------------------------------------------------------------------------------


def grid_mesh(nx: int = 6, ny: int = 5, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A flat (nx x ny)-vertex grid in the z=0 plane: vertices, triangle faces, RGB colours."""
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(nx, dtype=np.float32) * 0.1, np.arange(ny, dtype=np.float32) * 0.1)
    vertices = np.stack([xs.ravel(), ys.ravel(), np.zeros(nx * ny, np.float32)], axis=1)
    idx = np.arange(nx * ny).reshape(ny, nx)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.int32)
    colors = rng.integers(0, 256, (nx * ny, 3), dtype=np.uint8)
    return vertices, faces, colors


def write_scannet_scene(
    root: Path, scene_id: str, labels: np.ndarray, seed: int = 0, mesh: tuple | None = None
) -> Path:
    """A ScanNet-layout folder whose mesh has len(labels) vertices (labels: nyu40 ids, 0 = none):
    a flat grid, or ``mesh`` (vertices, faces) with random colours.

    Each vertex is its own segment (ids = vertex index * 2, so they are not contiguous) and each
    labelled vertex is grouped under a raw category name that maps to its nyu40 id.
    """
    names = {1: "wall", 2: "floor", 3: "cabinet", 4: "bed", 5: "chair", 7: "table", 22: "ceiling"}
    names[40] = "object"
    n = len(labels)
    if mesh is None:
        nx = int(np.ceil(np.sqrt(n)))
        vertices, faces, colors = grid_mesh(nx, int(np.ceil(n / nx)) + 1, seed)
        vertices, colors = vertices[:n], colors[:n]
        faces = faces[(faces < n).all(axis=1)]
    else:
        vertices, faces = mesh
        colors = np.random.default_rng(seed).integers(0, 256, (n, 3), dtype=np.uint8)
    folder = root / scene_id
    folder.mkdir(parents=True)
    fields = {**ply_fields(vertices, colors), "alpha": np.full(n, 255, np.uint8)}
    write_ply(folder / f"{scene_id}_vh_clean_2.ply", fields, faces)
    write_ply(
        folder / f"{scene_id}_vh_clean_2.labels.ply", {**fields, "label": labels.astype(np.uint16)}, faces
    )
    seg_ids = np.arange(n) * 2
    (folder / f"{scene_id}_vh_clean_2.0.010000.segs.json").write_text(
        json.dumps({"params": {"kThresh": "0.01"}, "sceneId": scene_id, "segIndices": seg_ids.tolist()})
    )
    groups = [
        {"id": k, "objectId": k, "segments": [int(seg_ids[i])], "label": names[int(lab)]}
        for k, (i, lab) in enumerate((i, lab) for i, lab in enumerate(labels) if lab)
    ]
    (folder / f"{scene_id}.aggregation.json").write_text(
        json.dumps(
            {
                "sceneId": scene_id,
                "appId": "test",
                "segGroups": groups,
                "segmentsFile": f"{scene_id}_vh_clean_2.0.010000.segs.json",
            }
        )
    )
    (folder / f"{scene_id}.txt").write_text(
        "axisAlignment = 0 -1 0 1 1 0 0 2 0 0 1 0 0 0 0 1\nsceneType = Bedroom / Hotel\n"
    )
    return folder


def _grid(origin, u, v, step: float):
    """A triangulated rectangle origin + s·u + t·v with about ``step`` spacing."""
    origin, u, v = (np.asarray(a, np.float64) for a in (origin, u, v))
    nu = max(2, int(round(np.linalg.norm(u) / step)) + 1)
    nv = max(2, int(round(np.linalg.norm(v) / step)) + 1)
    s, t = np.meshgrid(np.linspace(0, 1, nu), np.linspace(0, 1, nv), indexing="ij")
    verts = origin + s.reshape(-1, 1) * u + t.reshape(-1, 1) * v
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel()
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)])
    return verts, faces


def _box(x0, y0, z0, sx, sy, sz, step):
    """The five visible faces of an axis-aligned box (no bottom)."""
    o = np.array([x0, y0, z0])
    X, Y, Z = np.array([sx, 0, 0]), np.array([0, sy, 0]), np.array([0, 0, sz])
    return [
        _grid(o + Z, X, Y, step),
        _grid(o, X, Z, step),
        _grid(o + Y, Z, X, step),
        _grid(o, Z, Y, step),
        _grid(o + X, Y, Z, step),
    ]


def labelled_room(step: float = 0.1, unlabelled_half: bool = False, seed: int = 0):
    """A 4 × 3 × 2.5 m room (floor, four walls) with a table and two chairs; per-vertex nyu40 ids.
    ``unlabelled_half`` leaves everything with x < 2 unannotated (label 0)."""
    parts = [(_grid((0, 0, 0), (4, 0, 0), (0, 3, 0), step), FLOOR)]
    for o, u in (
        ((0, 0, 0), (4, 0, 0)),
        ((0, 3, 0), (4, 0, 0)),
        ((0, 0, 0), (0, 3, 0)),
        ((4, 0, 0), (0, 3, 0)),
    ):
        parts.append((_grid(o, u, (0, 0, 2.5), step), WALL))
    parts += [(g, TABLE) for g in _box(2.6, 1.0, 0.0, 1.0, 0.8, 0.75, step / 2)]
    parts += [(g, CHAIR) for g in _box(2.8, 0.4, 0.0, 0.45, 0.45, 0.9, step / 2)]
    parts += [(g, CHAIR) for g in _box(0.8, 2.0, 0.0, 0.45, 0.45, 0.9, step / 2)]
    verts, faces, labels, off = [], [], [], 0
    for (v, f), lab in parts:
        verts.append(v)
        faces.append(f + off)
        labels.append(np.full(len(v), lab))
        off += len(v)
    v = np.concatenate(verts).astype(np.float32)
    rng = np.random.default_rng(seed)
    v += rng.normal(0, 0.002, v.shape).astype(np.float32)  # scan-like noise, no exact ties
    lab = np.concatenate(labels).astype(np.int32)
    if unlabelled_half:
        lab[v[:, 0] < 2.0] = 0
    return v, np.concatenate(faces).astype(np.int32), lab


def write_room(root: Path, scene_id: str = "scene1000_00", **kw) -> Path:
    """The room in ScanNet layout: ``<id>_vh_clean_2.ply`` and ``.labels.ply``; returns the folder."""
    v, f, lab = labelled_room(**kw)
    folder = root / scene_id
    folder.mkdir(parents=True, exist_ok=True)
    grey = np.full((len(v), 3), 128, np.uint8)
    write_ply(folder / f"{scene_id}{MESH_SUFFIX}", ply_fields(v, grey), f)
    write_labelled_ply(folder / f"{scene_id}_vh_clean_2.labels.ply", v, f, lab)
    return folder


def write_box_room(path: Path, height: float = 2.6, up: str = "z", colors: bool = True) -> int:
    """A box room (floor, walls) of 4.4 x 3.2 m as a grid mesh with 10 cm spacing."""
    parts, faces, n = [], [], 0
    for plane in ("floor", "x0", "x1", "y0", "y1"):
        v, f, _ = grid_mesh(
            45 if plane in ("floor", "y0", "y1") else 33, 33 if plane == "floor" else int(height * 10) + 1
        )
        # grid step 0.1 m
        if plane == "x0" or plane == "x1":
            v = np.stack([np.full(len(v), 0.0 if plane == "x0" else 4.4), v[:, 0], v[:, 1]], 1)
        elif plane in ("y0", "y1"):
            v = np.stack([v[:, 0], np.full(len(v), 0.0 if plane == "y0" else 3.2), v[:, 1]], 1)
        parts.append(v)
        faces.append(f + n)
        n += len(v)
    v = np.concatenate(parts).astype(np.float32)
    if up == "y":
        v = np.stack([v[:, 0], v[:, 2], -v[:, 1]], 1)
    rgb = np.tile(np.array([200, 180, 160], np.uint8), (n, 1)) if colors else None
    write_ply(path, ply_fields(v, rgb), np.concatenate(faces))
    return n


def ply_records(vertices, colors, labels=None):
    dt = [("x", "f4"), ("y", "f4"), ("z", "f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")]
    if labels is not None:
        dt.append(("label", "u2"))
    rec = np.empty(len(vertices), dtype=dt)
    rec["x"], rec["y"], rec["z"] = vertices.T
    rec["red"], rec["green"], rec["blue"] = colors.T
    if labels is not None:
        rec["label"] = labels
    return rec


def write_with_plyfile(path, vertices, faces, colors, text):
    face = np.empty(len(faces), dtype=[("vertex_indices", "i4", (3,))])
    face["vertex_indices"] = faces
    PlyData(
        [PlyElement.describe(ply_records(vertices, colors), "vertex"), PlyElement.describe(face, "face")],
        text=text,
    ).write(str(path))


def write_bad_meshes(tmp_path: Path) -> dict[str, str]:
    """Broken and odd mesh files in ``tmp_path``: file name -> what the error about it says."""
    v, f, c = grid_mesh(4, 4)
    good = tmp_path / "good.ply"
    write_with_plyfile(good, v, f, c, text=False)
    data = good.read_bytes()
    (tmp_path / "empty.ply").write_bytes(b"")
    (tmp_path / "truncated.ply").write_bytes(data[: len(data) - 20])
    (tmp_path / "novertex.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n"
    )
    (tmp_path / "zero.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\n"
        b"end_header\n"
    )
    nan_v = v.copy()
    nan_v[2, 1] = np.nan
    write_with_plyfile(tmp_path / "nan.ply", nan_v, f, c, text=False)
    bad_f = f.copy()
    bad_f[0, 0] = 99
    write_with_plyfile(tmp_path / "range.ply", v, bad_f, c, text=False)
    (tmp_path / "garbage.ply").write_bytes(b"not a ply at all\n")
    write_with_plyfile(
        tmp_path / "point.ply", np.full_like(v, 0.5), f, c, text=False
    )  # every vertex at one spot
    (tmp_path / "relative.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n"
    )  # trimesh misreads these
    return {
        "empty.ply": "empty",
        "truncated.ply": "truncated",
        "novertex.ply": "no vertex element",
        "zero.ply": "no vertices",
        "nan.ply": "1 of 16 vertices have NaN",
        "range.ply": "out of range",
        "garbage.ply": "not a PLY",
        "missing.ply": "no such file",
        "point.ply": "all 16 vertices are at one point",
        "relative.obj": "faces use relative",
    }


# -- a tiny joint network ----------------------------------------------------------------------------

TINY_LOCAL = (LevelConfig(128, 0.3, 8, (16, 16)), LevelConfig(32, 0.6, 8, (16, 24)))
TINY_SCENE = (LevelConfig(256, 0.5, 8, (16, 16)), LevelConfig(64, 1.0, 8, (16, 20)))


def tiny(ablation: str = "full", **kw) -> JointNetConfig:
    return preset(
        "lite",
        ablation,
        num_points=512,
        scene_points=1024,
        local_levels=TINY_LOCAL,
        scene_levels=TINY_SCENE,
        decoder_mlp=(16, 16),
        head_channels=16,
        image_feature_dim=5,
        **kw,
    )


def surface_cloud(n: int, seed: int, batch: int = 2) -> torch.Tensor:
    """Points on the walls and floor of a 2 × 2 × 1 m box (like a scanned room corner), in random order."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(batch):
        p = rng.random((n, 3)) * [2.0, 2.0, 1.0]
        face = rng.integers(0, 3, n)
        p[face == 0, 2] = 0.0
        p[face == 1, 0] = 0.0
        p[face == 2, 1] = 0.0
        out.append(p + rng.normal(0, 0.005, (n, 3)))
    return torch.tensor(np.stack(out), dtype=torch.float32)


def network_inputs(cfg: JointNetConfig, batch: int = 2, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    xyz = surface_cloud(cfg.num_points, seed, batch)
    sxyz = surface_cloud(cfg.scene_points, seed + 1, batch) * 1.5
    return (
        xyz,
        torch.randn(batch, cfg.num_points, cfg.in_channels, generator=g),
        sxyz,
        torch.randn(batch, cfg.scene_points, cfg.in_channels, generator=g),
    )


# -- plain references ---------------------------------------------------------------------------------


def brute_fps(xyz: np.ndarray, n: int, start: int) -> list[int]:
    picked = [start]
    best = np.full(len(xyz), np.inf)
    for _ in range(n - 1):
        best = np.minimum(best, ((xyz - xyz[picked[-1]]) ** 2).sum(1))
        picked.append(int(best.argmax()))
    return picked


def brute_ball(xyz: np.ndarray, centres: np.ndarray, r: float, k: int) -> np.ndarray:
    """Python reference: first k indices (index order) with d² < r², padded by the first."""
    out = np.zeros((len(centres), k), np.int64)
    for i, c in enumerate(centres):
        d = xyz - c
        d2 = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2]
        hits = [j for j in range(len(xyz)) if d2[j] < np.float32(r * r)][:k]
        hits = hits or [0]
        out[i] = hits + [hits[0]] * (k - len(hits))
    return out


def dense_ball_query(xyz: torch.Tensor, centres: torch.Tensor, r: float, k: int) -> torch.Tensor:
    """Ball query from all pairwise distances: the first k indices (index order) with d² < r², padded
    by the first (index 0 for an empty ball)."""
    d2 = torch.cdist(centres, xyz, compute_mode="donot_use_mm_for_euclid_dist") ** 2
    n = xyz.shape[1]
    key = torch.where(d2 < r * r, torch.arange(n), n).sort(dim=-1).values[..., :k]
    first = torch.where(key[..., :1] == n, 0, key[..., :1])
    return torch.where(key == n, first, key)


def dense_three_nn(
    target: torch.Tensor, source: torch.Tensor, feats: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """3-NN interpolation from all pairwise distances: the neighbours' indices and the
    inverse-distance-weighted features."""
    d2 = ((target[:, :, None, :] - source[:, None, :, :]) ** 2).sum(-1)
    v, i = torch.topk(d2, 3, dim=-1, largest=False)
    w = 1.0 / v.clamp_min(1e-10)
    w = w / w.sum(-1, keepdim=True)
    return i, ops.interpolate(feats, i, w)


def dense_view_sums(
    triangle: np.ndarray, bary: np.ndarray, faces: np.ndarray, features: torch.Tensor, num_vertices: int
) -> np.ndarray:
    """The direct reference for one view: upsample to full resolution, L2-normalise every pixel,
    scatter-add ``bary · feature`` into the three vertices: (N, C) float64 sums (it materialises
    H×W×C floats)."""
    height, width = triangle.shape
    up = F.interpolate(features[None].float(), size=(height, width), mode="bilinear", align_corners=False)[0]
    up = F.normalize(up, dim=0, eps=NORM_EPS).reshape(up.shape[0], -1).T
    hit = torch.from_numpy(triangle.ravel() >= 0)
    tri = torch.from_numpy(triangle.ravel()[hit.numpy()])
    b = torch.from_numpy(bary.reshape(-1, 3)[hit.numpy()]).double()
    pix = up[hit].double()
    out = torch.zeros(num_vertices, up.shape[1], dtype=torch.float64)
    face_t = torch.from_numpy(np.asarray(faces, dtype=np.int64))
    for k in range(3):
        out.index_add_(0, face_t[tri, k], b[:, k : k + 1] * pix)
    return out.numpy()


def loop_confusion(pairs: list[tuple[Path, Path]]) -> np.ndarray:
    """The official script's rules, written as it writes them: parse each line with ``int``, then
    visit one vertex at a time, test it against the numpy array of valid ids and add to a 41 x 41
    numpy matrix."""
    valid = np.array(VALID_CLASS_IDS)
    confusion = np.zeros((41, 41), dtype=np.uint64)
    for pred_path, gt_path in pairs:
        pred = np.array([int(x) for x in pred_path.read_text().splitlines()])
        gt = np.array([int(x) for x in gt_path.read_text().splitlines()])
        for i in range(gt.shape[0]):
            if gt[i] not in valid:
                continue
            p = pred[i] if pred[i] in valid else 40
            confusion[gt[i]][p] += 1
    return confusion


def loop_plane(origin, eu, ev, us, vs) -> tuple[np.ndarray, np.ndarray]:
    """The same grid as ``plane``, one vertex and one cell at a time."""
    points, faces = [], []
    for u in us:
        for v in vs:
            points.append([origin[k] + u * eu[k] + v * ev[k] for k in range(3)])
    nv = len(vs)
    cells = []
    for i in range(len(us) - 1):
        for j in range(nv - 1):
            cells.append((i * nv + j, (i + 1) * nv + j, (i + 1) * nv + j + 1, i * nv + j + 1))
    faces = [(a, b, c) for a, b, c, _ in cells] + [(a, c, d) for a, _, c, d in cells]
    return np.array(points), np.array(faces)
