"""Training data of the joint network: per-scene arrays, sub-volume and scene samples, and class
weights.

A training sample follows the authors' code (``scannet_dataset.py``): the whole scene is rotated
about z by a random angle; a 1.5 × 1.5 m column over the full scene height around a random vertex
is the core, widened by a 0.2 m context margin whose points carry zero loss weight; up to 10
centres are tried until at least 70 % of the points in the widened box are annotated core points
(else the last try is used); 8192 points are drawn from the widened box with replacement and
16384 from the whole scene. Input dropout as the original: a ratio r ~ U[0, 0.875), each window
point with u ≤ r is replaced by the first drawn point and gets weight 0. With
``feature_dropout`` p, a share p of the samples have their image features zeroed (what an unseen
vertex has), window and scene sample alike.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from jpseg.classes import IGNORE_INDEX, NUM_CLASSES, nyu40_to_index
from jpseg.errors import InputError
from jpseg.geometry import surface_normals
from jpseg.io.layout import features_dir
from jpseg.io.scannet import SceneRef
from jpseg.io.stamp import made_from_mesh
from jpseg.points.config import JointNetConfig, SampleConfig  # noqa: F401 (SampleConfig re-exported)
from jpseg.provenance import backprojection_stamp

FEATURES_FILE = "features.npy"


@dataclass
class SceneArrays:
    """One scene in memory: xyz (N, 3) f32, normals (N, 3) f32, train-index labels (N,) uint8
    (255 = ignore) and image features (N, D) float16 or None (may be a read-only memory map)."""

    scene_id: str
    xyz: np.ndarray
    normals: np.ndarray
    labels: np.ndarray
    features: np.ndarray | None = None
    _centred: np.ndarray | None = field(default=None, repr=False, compare=False)
    _xy_tree: object = field(default=None, repr=False, compare=False)
    _features_t: torch.Tensor | None = field(default=None, repr=False, compare=False)

    def point_features(self, idx: np.ndarray, config: JointNetConfig, rotation: np.ndarray | None = None):
        """The network's per-point input (len(idx), C) float32: normals (turned by ``rotation``, a
        3×3 matrix, when given) then image features, written into one array."""
        out = np.empty((len(idx), config.in_channels), np.float32)
        if config.use_normals:
            normals = self.normals[idx]
            out[:, :3] = normals if rotation is None else normals @ rotation.T
        if config.use_image_features:  # torch's gather and float16 conversion: ~2.5x numpy's
            torch.from_numpy(out[:, 3 * config.use_normals :]).copy_(
                self.features_tensor().index_select(0, torch.from_numpy(np.asarray(idx, np.int64)))
            )
        return out

    def features_tensor(self) -> torch.Tensor:
        """:attr:`features` as a tensor sharing its memory (kept; never written)."""
        if self._features_t is None:
            with warnings.catch_warnings():  # a read-only memory map: torch warns that it is not writable
                warnings.simplefilter("ignore", UserWarning)
                self._features_t = torch.from_numpy(self.features)
        return self._features_t

    def xy_tree(self):
        """A KD-tree of :meth:`centred`'s xy (kept)."""
        if self._xy_tree is None:
            from scipy.spatial import cKDTree

            self._xy_tree = cKDTree(self.centred()[:, :2])
        return self._xy_tree

    def centred(self) -> np.ndarray:
        """xyz less the centre of its xy bounding box (what :func:`rotate_z` turns; kept)."""
        if self._centred is None:
            self._centred = self.xyz - xy_centre(self.xyz)
        return self._centred


def load_scene(
    ref: SceneRef,
    config: JointNetConfig,
    out_root: Path | None = None,
    source: str = "synthetic",
    require_labels: bool = True,
) -> SceneArrays:
    """Read a scene's mesh, ground truth (as train indices) and, when the config uses them, its
    back-projected image features from ``features_dir(out_root, id, source)/features.npy``."""
    mesh = ref.read_mesh()
    n = mesh.num_vertices
    if require_labels:
        gt = ref.ground_truth()
        if len(gt) != n:
            raise InputError(
                f"ground truth has {len(gt)} labels for {n} vertices", ref.folder or ref.mesh_path
            )
        labels = nyu40_to_index(gt)
    else:
        labels = np.full(n, IGNORE_INDEX, np.uint8)
    features = None
    if config.use_image_features:
        if out_root is None:
            raise InputError(
                "this network uses image features: an output root with backproject results is needed",
                ref.mesh_path,
            )
        folder = features_dir(out_root, ref.id, source)
        features = read_features(folder / FEATURES_FILE, n, config.image_feature_dim)
        if not made_from_mesh(backprojection_stamp(folder), ref.mesh_path, mesh):
            raise InputError(
                f"the {source} features were not made from {ref.mesh_path.resolve()} as it is "
                "now: run `jpseg backproject` again",
                folder,
            )
    return SceneArrays(ref.id, mesh.vertices.astype(np.float32), surface_normals(mesh), labels, features)


def read_features(path: Path, num_vertices: int, dim: int) -> np.ndarray:
    """Per-vertex image features (memory-mapped), checked against the mesh and the network."""
    if not path.is_file():
        raise InputError(
            "no image features (run `jpseg backproject` first, or train without image features)", path
        )
    try:
        arr = np.load(path, mmap_mode="r")
    except (ValueError, OSError) as exc:
        raise InputError(f"not a readable .npy file ({exc})", path) from None
    if arr.ndim != 2 or arr.shape != (num_vertices, dim):
        raise InputError(f"features have shape {arr.shape}, expected ({num_vertices}, {dim})", path)
    return arr


def class_weights(label_counts: np.ndarray) -> np.ndarray:
    """PointNet++'s weights ``1 / ln(1.2 + f_c)``, with f_c the class's share of the annotated
    training vertices (so 1/ln 2.2 ≈ 1.27 for a class that is everything, 1/ln 1.2 ≈ 5.48 for an
    absent one)."""
    counts = np.asarray(label_counts, np.float64)
    freq = counts / max(counts.sum(), 1.0)
    return (1.0 / np.log(1.2 + freq)).astype(np.float32)


def label_counts(scenes: list[SceneArrays]) -> np.ndarray:
    """Annotated vertices per class over the given scenes."""
    total = np.zeros(NUM_CLASSES, np.int64)
    for s in scenes:
        lab = s.labels[s.labels != IGNORE_INDEX].astype(np.int64)
        total += np.bincount(lab, minlength=NUM_CLASSES)[:NUM_CLASSES]
    return total


def z_rotation(angle: float) -> np.ndarray:
    """The 3×3 float32 rotation about z by ``angle``."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], np.float32)


def xy_centre(xyz: np.ndarray) -> np.ndarray:
    """The centre of ``xyz``'s xy bounding box, at z = 0 (float32 (3,))."""
    centre = np.zeros(3, np.float32)
    centre[:2] = (xyz[:, :2].min(0) + xyz[:, :2].max(0)) / 2
    return centre


def rotate_z(xyz: np.ndarray, angle: float, normals: np.ndarray | None = None):
    """Rotate points about the z axis through their xy bounding-box centre (and normals alike)."""
    rot = z_rotation(angle)
    out = (xyz - xy_centre(xyz)) @ rot.T
    return out.astype(np.float32), None if normals is None else (normals @ rot.T).astype(np.float32)


def box_points(xyz: np.ndarray, centre_xy: np.ndarray, half: float, margin: float):
    """Indices of the points in the column ``centre ± (half + margin)`` (full height), and the mask
    of those inside the core ``centre ± half``."""
    dx, dy = np.abs(xyz[:, 0] - centre_xy[0]), np.abs(xyz[:, 1] - centre_xy[1])
    inside = np.flatnonzero((dx <= half + margin) & (dy <= half + margin))
    mask = (dx[inside] <= half) & (dy[inside] <= half)
    return inside, mask


@dataclass
class SubVolume:
    """A chosen training column: widened-box point indices, their core mask, the centre (xy),
    the annotated share that the 70 % rule tested, and how many tries it took."""

    points: np.ndarray
    core: np.ndarray
    centre: np.ndarray
    share: float
    tries: int


Column = Callable[[int], tuple[np.ndarray, np.ndarray, np.ndarray]]


def choose_subvolume(
    xyz: np.ndarray,
    labels: np.ndarray,
    rng: np.random.Generator,
    cfg: SampleConfig,
    column: Column | None = None,
) -> SubVolume:
    """Try up to ``cfg.tries`` random vertex centres until the annotated core points are at least
    ``min_annotated`` of the widened box's points; else keep the last try (as the original).
    ``column(vertex)``: ``(points, core mask, centre xy)`` of the column around that vertex, as
    :func:`box_points` on ``xyz`` gives them (the default)."""
    half = cfg.block / 2
    annotated = labels != IGNORE_INDEX
    if column is None:

        def column(v: int):
            return (*box_points(xyz, xyz[v, :2], half, cfg.margin), xyz[v, :2])

    attempt = 0
    while attempt < max(cfg.tries, 1):
        attempt += 1
        idx, mask, centre = column(rng.integers(len(xyz)))
        share = float((annotated[idx] & mask).sum()) / max(len(idx), 1)
        if share >= cfg.min_annotated:
            break
    return SubVolume(idx, mask, centre, share, attempt)


@dataclass
class Sample:
    """One training example, ready to batch (float32 / int64 arrays)."""

    xyz: np.ndarray  # (n, 3)
    feats: np.ndarray  # (n, C)
    labels: np.ndarray  # (n,) train indices, 255 = ignore
    weights: np.ndarray  # (n,) loss weights (0 in the margin, for ignored labels and dropped points)
    scene_xyz: np.ndarray  # (s, 3), empty without global context
    scene_feats: np.ndarray  # (s, C)


class _Turned:
    """A scene's xyz turned about z as :func:`rotate_z` turns it, computed only for the rows used
    (a row of the matmul does not depend on the others: the same float32 values)."""

    def __init__(self, scene: SceneArrays, rot: np.ndarray):
        self.scene, self.rot_t = scene, np.ascontiguousarray(rot.T)

    def __getitem__(self, idx: np.ndarray) -> np.ndarray:
        return self.scene.centred()[idx] @ self.rot_t

    def column(self, half: float, margin: float) -> Column:
        """:func:`choose_subvolume`'s ``column`` in the turned frame: the candidates within the
        column's circumscribed circle (distances do not change when turning) from a KD-tree of
        the scene, then :func:`box_points`' exact test on them (ascending, as over all points)."""
        reach = (half + margin) * np.sqrt(2) * (1 + 1e-5) + 1e-4

        def column(v: int):
            centre = self[np.array([v])][0, :2]
            cand = np.sort(
                np.asarray(
                    self.scene.xy_tree().query_ball_point(self.scene.centred()[v, :2], reach), np.int64
                )
            )
            idx, mask = box_points(self[cand], centre, half, margin)
            return cand[idx], mask, centre

        return column


def make_sample(
    scene: SceneArrays, net: JointNetConfig, cfg: SampleConfig, weights: np.ndarray, rng: np.random.Generator
) -> Sample:
    """Cut one training sample from a scene (see the module docstring for the recipe)."""
    xyz, rot, column = scene.xyz, None, None
    if cfg.rotate:  # as rotate_z, but only where used: the column's points, the drawn points, normals
        rot = z_rotation(rng.uniform(0, 2 * np.pi))
        xyz = _Turned(scene, rot)
        column = xyz.column(cfg.block / 2, cfg.margin)
    sub = choose_subvolume(scene.xyz, scene.labels, rng, cfg, column)
    pick = rng.integers(len(sub.points), size=net.num_points)
    pts, core = sub.points[pick], sub.core[pick]
    if cfg.max_dropout > 0:
        ratio = rng.uniform(0, cfg.max_dropout)
        dropped = rng.random(net.num_points) <= ratio
        pts = np.where(dropped, pts[0], pts)
        core = np.where(dropped, core[0], core)
    else:
        dropped = np.zeros(net.num_points, bool)
    labels = scene.labels[pts].astype(np.int64)
    valid = labels != IGNORE_INDEX
    w = np.where(valid, weights[np.minimum(labels, NUM_CLASSES - 1)], 0.0) * core * ~dropped
    if net.use_scene:
        spts = rng.integers(len(scene.xyz), size=net.scene_points)
        s_xyz, s_feats = xyz[spts], scene.point_features(spts, net, rot)
    else:
        s_xyz, s_feats = np.zeros((0, 3), np.float32), np.zeros((0, net.in_channels), np.float32)
    feats = scene.point_features(pts, net, rot)
    if net.use_image_features and cfg.feature_dropout > 0 and rng.random() < cfg.feature_dropout:
        feats[:, 3 * net.use_normals :] = 0.0
        s_feats[:, 3 * net.use_normals :] = 0.0
    return Sample(xyz[pts], feats, labels, w.astype(np.float32), s_xyz, s_feats)


def collate(samples: list[Sample], device: torch.device | str = "cpu") -> dict[str, torch.Tensor]:
    """Stack samples into batch tensors on ``device``."""

    def stack(name: str) -> torch.Tensor:
        return torch.from_numpy(np.stack([getattr(s, name) for s in samples])).to(device)

    return {name: stack(name) for name in ("xyz", "feats", "labels", "weights", "scene_xyz", "scene_feats")}
