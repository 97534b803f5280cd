"""Sliding-window inference of the joint point network over a whole scene (paper sections 3.3, 5.2).

Windows are columns of the scene's full height with a ``window`` × ``window`` core (1.5 m), placed
every ``stride`` (0.45 m) in x and y over the scene's extent padded by ``padding`` (0.5 m, the
paper; the authors' code used 0.75 m). Each window's points, with a ``margin`` (0.2 m) of context
around the core, go through the network; the class probabilities of the core points are summed
over all windows, and a vertex's label is the argmax.

The network takes a fixed number of points per window (8192 for the paper's preset); a window
holds more or fewer. Two ways to cover every core vertex (``cover``):

- ``interpolate`` (default): one random sample of the network's size per window (with
  replacement when the window is smaller), as in training; every core vertex then takes the
  inverse-squared-distance 3-NN interpolation of the sampled points' probabilities (an exact hit
  takes its own). One forward pass per window.
- ``chunks``: the window is split into random, equally sized disjoint chunks of at most the
  network's size, each padded by repeating its own points, so every core vertex is labelled by the
  network directly. ``ceil(points / size)`` passes per window (about 3 for ScanNet-density scenes
  and the paper's 8192).

Padded repeats never vote twice.

The scene encoder does not depend on the window, so it runs once per scene on a random sample of
``scene_points`` vertices (optionally ``scene_samples`` times, each sample voting with all
windows); the original recomputed it for every window.

With ``rotations`` N > 1 the whole scene is labelled N times, turned about z (around its xy
bounding box's centre) by 360/N degrees more each time, with its own windows, and every pass
votes: the network is trained on scenes turned at random, so each turn is a fair reading, and
their errors are partly independent. Turn k > 0 draws its samples from its own generator (seeded
``[seed, k]``), so turn 0 is what one rotation gives, and it is planned only when it runs.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import partial
from typing import Any

import numpy as np
import torch

from jpseg.classes import NUM_CLASSES
from jpseg.geometry import fill_uncovered
from jpseg.points import ops
from jpseg.points.data import box_points, xy_centre, z_rotation
from jpseg.points.network import JointNet, SceneEncoding
from jpseg.points.settings import COVER_MODES, WindowSettings
from jpseg.progress import NULL, Reporter


def window_corners(xy_min: np.ndarray, xy_max: np.ndarray, s: WindowSettings) -> np.ndarray:
    """Lower-left corners (K, 2) of the window cores: from ``min - padding`` in steps of ``stride``
    until a core reaches ``max + padding`` (at least one window per axis)."""
    lo, counts = _grid(xy_min, xy_max, s)
    xs = lo[0] + s.stride * np.arange(counts[0])
    ys = lo[1] + s.stride * np.arange(counts[1])
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.stack([gx.ravel(), gy.ravel()], axis=1)


@dataclass
class Chunk:
    """One network input: ``points`` indices (num_points,); ``votes`` marks the entries whose own
    probabilities add to the scene's scores (core points, first occurrence only); ``targets`` are
    further core vertices that take the 3-NN interpolation of the chunk's unique points."""

    window: int
    points: np.ndarray
    votes: np.ndarray
    targets: np.ndarray | None = None


def window_points(xyz: np.ndarray, s: WindowSettings) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """``(window, point indices, core mask)`` of every window of the grid: exactly what
    :func:`box_points` over the whole scene gives (the same points in the same ascending order),
    from one sort by x and the box test on each window's few candidates."""
    half = s.window / 2
    by_x = np.argsort(xyz[:, 0], kind="stable")
    sorted_x = xyz[by_x, 0].astype(np.float64)
    reach = half + s.margin + 1e-3  # a little wider than the box: the exact test decides
    for w, corner in enumerate(window_corners(xyz[:, :2].min(0), xyz[:, :2].max(0), s)):
        cx = corner[0] + half
        lo = np.searchsorted(sorted_x, cx - reach, side="left")
        hi = np.searchsorted(sorted_x, cx + reach, side="right")
        cand = np.sort(by_x[lo:hi])
        inside, core = box_points(xyz[cand], corner + half, half, s.margin)
        yield w, cand[inside], core


def _grid(xy_min: np.ndarray, xy_max: np.ndarray, s: WindowSettings) -> tuple[np.ndarray, np.ndarray]:
    """The grid's lower-left corner and its window count along x and y."""
    lo, counts = _grid_counts(xy_min, xy_max, s)
    return lo, counts.astype(np.int64)


def _grid_counts(xy_min: np.ndarray, xy_max: np.ndarray, s: WindowSettings) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_grid` with the counts as float64 (a huge extent's count does not wrap round)."""
    lo = np.asarray(xy_min, np.float64) - s.padding
    span = np.asarray(xy_max, np.float64) + s.padding - lo
    return lo, np.maximum(1.0, np.ceil(np.maximum(span - s.window, 0.0) / s.stride - 1e-9) + 1)


def window_count(xyz: np.ndarray, s: WindowSettings) -> int:
    """How many windows the grid over this scene's extent has (empty ones included), without
    building the grid."""
    _, counts = _grid_counts(xyz[:, :2].min(0), xyz[:, :2].max(0), s)
    return int(counts[0]) * int(counts[1])


def plan_chunks(
    xyz: np.ndarray, num_points: int, s: WindowSettings, rng: np.random.Generator
) -> tuple[list[Chunk], int]:
    """All chunks of all non-empty windows, and the number of windows."""
    if s.cover not in COVER_MODES:
        raise ValueError(f"cover must be one of {', '.join(COVER_MODES)}, not {s.cover!r}")
    chunks: list[Chunk] = []
    windows = 0
    for w, idx, core in window_points(xyz, s):
        if not core.any():
            continue
        windows += 1
        if s.cover == "interpolate" and len(idx) > num_points:
            pick = rng.choice(len(idx), num_points, replace=False)
            votes = core[pick]
            sampled = np.zeros(len(idx), bool)
            sampled[pick] = True
            chunks.append(Chunk(w, idx[pick], votes, idx[core & ~sampled]))
            continue
        parts = math.ceil(len(idx) / num_points)
        perm = rng.permutation(len(idx))
        for part in np.array_split(perm, parts):
            pad = rng.choice(part, num_points - len(part)) if len(part) < num_points else part[:0]
            pick = np.concatenate([part, pad])
            votes = np.zeros(num_points, bool)
            votes[: len(part)] = core[part]
            chunks.append(Chunk(w, idx[pick], votes))
    return chunks, windows


@dataclass
class WindowScores:
    """Summed class probabilities (N, 20) float32, votes per vertex, and run statistics."""

    scores: np.ndarray
    votes: np.ndarray
    stats: dict[str, Any]

    def labels(self, xyz: np.ndarray) -> np.ndarray:
        """Train-index argmax per vertex; a vertex no window covered takes its nearest covered vertex's."""
        return fill_uncovered(xyz, self.scores.argmax(axis=1), self.votes > 0)

    def probabilities(self) -> np.ndarray:
        """Per vertex, the class probabilities averaged over its votes (N, 20) float32; 0 where uncovered."""
        return self.scores / np.maximum(self.votes, 1)[:, None]

    def blend_in(self, other: WindowScores, share: float) -> WindowScores:
        """Per vertex, ``1 - share`` of these probabilities plus ``share`` of ``other``'s, as one
        vote (a vertex only one of the two covered takes that one's); the stats stay these. The
        result holds this object's scores array, scaled in place (as is ``other``'s: a large scene
        holds no third (N, 20) array), so neither object is to be read after."""
        mine, theirs = self.votes > 0, other.votes > 0
        w_mine = np.where(theirs, np.float32(1.0 - share), np.float32(1.0)) * mine / np.maximum(self.votes, 1)
        w_theirs = np.where(mine, np.float32(share), np.float32(1.0)) * theirs / np.maximum(other.votes, 1)
        mix = np.multiply(self.scores, w_mine[:, None].astype(np.float32), out=self.scores)
        mix += np.multiply(other.scores, w_theirs[:, None].astype(np.float32), out=other.scores)
        return WindowScores(mix, (mine | theirs).astype(self.votes.dtype), self.stats)

    def confidence(self, xyz: np.ndarray, labels: np.ndarray | None = None) -> np.ndarray:
        """Per vertex, the probability of its label (train index; by default the winning class)
        summed over the vertex's votes, divided by the votes (float32 in [0, 1]); an uncovered
        vertex takes its nearest covered vertex's."""
        chosen = self.scores.argmax(axis=1) if labels is None else labels
        mean = np.take_along_axis(self.scores, chosen[:, None].astype(np.int64), 1)[:, 0] / np.maximum(
            self.votes, 1
        )
        return fill_uncovered(xyz, mean.astype(np.float32), self.votes > 0)


#: Scene samples encoded per pass; each window draws one of them. Training gives every window a
#: sample of its own; one sample shared by all windows made every vote of a vertex carry the same
#: sampling noise, while a pool this size costs about one encoding per eight windows.
SCENE_POOL = 32


def _scene_pool(
    net: JointNet,
    xyz: torch.Tensor,
    feats: Callable[[torch.Tensor], torch.Tensor],
    rng: np.random.Generator,
    batch: int,
    device: torch.device | str,
    autocast: Callable,
) -> SceneEncoding:
    """:data:`SCENE_POOL` scene samples of ``net.config.scene_points`` points, encoded ``batch`` at a time."""
    parts = []
    for start in range(0, SCENE_POOL, batch):
        size = (min(batch, SCENE_POOL - start), net.config.scene_points)
        pick = torch.from_numpy(rng.integers(len(xyz), size=size))
        with autocast():
            parts.append(net.encode_scene(xyz[pick].to(device), feats(pick).to(device)))
    return SceneEncoding.cat(parts)


def _rows(
    features: np.ndarray | Callable[[np.ndarray], np.ndarray],
) -> Callable[[torch.Tensor], torch.Tensor]:
    """The gather ``idx (...) -> (..., C)`` float32 of :func:`sliding_window`'s ``features``."""
    if callable(features):
        return lambda idx: torch.from_numpy(features(idx.reshape(-1).numpy())).reshape(*idx.shape, -1)
    table = torch.from_numpy(np.ascontiguousarray(features, np.float32))
    return lambda idx: table[idx]


def _turned(xyz: np.ndarray, angle: float) -> tuple[np.ndarray, np.ndarray | None]:
    """``xyz`` turned about z by ``angle`` around its xy bounding box's centre (float32), and the
    rotation; for angle 0 the scene as given and None."""
    if angle == 0:
        return xyz, None
    rot, centre = z_rotation(angle), xy_centre(xyz)
    return ((xyz - centre) @ rot.T + centre).astype(np.float32), rot


def _turn_normals(
    rows: Callable[[torch.Tensor], torch.Tensor], rot: np.ndarray
) -> Callable[[torch.Tensor], torch.Tensor]:
    """``rows`` with the normals (the first 3 input channels) turned by ``rot`` (in place: the rows
    :func:`_rows` gives are fresh tensors)."""
    rot_t = torch.from_numpy(np.ascontiguousarray(rot.T))

    def turned(idx: torch.Tensor) -> torch.Tensor:
        out = rows(idx)
        out[..., :3] = out[..., :3] @ rot_t
        return out

    return turned


def _vote(
    scores: torch.Tensor,
    votes: torch.Tensor,
    batch: list[Chunk],
    idx: torch.Tensor,
    probs: torch.Tensor,
    xyz: torch.Tensor,
) -> None:
    """Add a batch's class probabilities to ``scores`` (one vote each): its voting points' own,
    and each chunk's other core vertices' by 3-NN interpolation from the chunk's points."""
    mask = torch.from_numpy(np.stack([c.votes for c in batch]))
    target = idx[mask]
    scores.index_add_(0, target, probs[mask])
    votes.index_add_(0, target, torch.ones_like(target, dtype=torch.int32))
    for c, p in zip(batch, probs, strict=True):
        if c.targets is not None and len(c.targets):
            t = torch.from_numpy(c.targets)
            nn_weights = ops.three_nn_weights(xyz[t][None], xyz[c.points][None])
            scores.index_add_(0, t, ops.interpolate(p[None], *nn_weights)[0])
            votes.index_add_(0, t, torch.ones_like(t, dtype=torch.int32))


@torch.inference_mode()
def sliding_window(
    net: JointNet,
    xyz: np.ndarray,
    features: np.ndarray | Callable[[np.ndarray], np.ndarray],
    settings: WindowSettings = WindowSettings(),
    device: torch.device | str = "cpu",
    reporter: Reporter = NULL,
) -> WindowScores:
    """Score every vertex of a scene. ``xyz`` (N, 3) and ``features`` are the network's inputs
    for every vertex, in one frame: an (N, C) array (C = ``net.config.in_channels``), or a function
    that gives the (len(idx), C) float32 rows of vertex indices ``idx`` (so that a large scene's
    inputs are made batch by batch, never all at once). ``net`` itself is not changed: the windows
    run through its BatchNorm-folded copy."""
    net = net.folded()
    cfg = net.config
    rng = np.random.default_rng(settings.seed)
    t0 = time.perf_counter()
    count = settings.rotations or 1
    plan = plan_chunks(xyz, cfg.num_points, settings, rng)  # (turn 0's first: it sizes the bar)
    rows = _rows(features)
    scores = torch.zeros(len(xyz), NUM_CLASSES, dtype=torch.float32)
    votes = torch.zeros(len(xyz), dtype=torch.int32)
    samples = max(1, settings.scene_samples) if cfg.use_scene else 1
    autocast = partial(torch.autocast, torch.device(device).type, dtype=torch.bfloat16, enabled=settings.bf16)
    scene_s, windows, inputs, per_turn = 0.0, 0, 0, len(plan[0])
    with reporter.task("point network", total=per_turn * samples * count) as advance:
        for k in range(count):  # (one turn's plan at a time: a large scene's plans are large)
            turned, rot = _turned(xyz, 2 * math.pi * k / count)
            turn_rng = rng if k == 0 else np.random.default_rng([settings.seed, k])
            if k:
                plan = plan_chunks(turned, cfg.num_points, settings, turn_rng)
            chunks, w = plan
            windows, inputs = windows + w, inputs + len(chunks)
            xyz_t = torch.from_numpy(np.ascontiguousarray(turned, np.float32))
            feat_t = rows if rot is None or not cfg.use_normals else _turn_normals(rows, rot)
            step = per_turn / max(len(chunks), 1)  # (a turn's windows count as turn 0's on the bar)
            for _ in range(samples):
                t = time.perf_counter()
                pool = (
                    _scene_pool(net, xyz_t, feat_t, turn_rng, settings.batch_size, device, autocast)
                    if cfg.use_scene
                    else None
                )
                scene_s += time.perf_counter() - t
                for b in range(0, len(chunks), settings.batch_size):
                    batch = chunks[b : b + settings.batch_size]
                    idx = torch.from_numpy(np.stack([c.points for c in batch]))
                    scene = (
                        None
                        if pool is None
                        else pool.take(torch.from_numpy(turn_rng.integers(SCENE_POOL, size=len(batch))))
                    )
                    with autocast():
                        logits = net.forward_window(xyz_t[idx].to(device), feat_t(idx).to(device), scene)
                    probs = torch.softmax(logits.float(), dim=-1).cpu()
                    _vote(scores, votes, batch, idx, probs, xyz_t)
                    advance(len(batch) * step)
    total_s = time.perf_counter() - t0
    covered = votes > 0
    stats = {
        "windows": windows,
        "network_inputs": inputs,
        "cover": settings.cover,
        "rotations": count,
        "scene_samples": samples,
        "uncovered_vertices": int((~covered).sum()),
        "mean_votes": float(votes[covered].float().mean()) if covered.any() else 0.0,
        "scene_encoder_seconds": round(scene_s, 3),
        "seconds": round(total_s, 3),
        "windows_per_second": round(windows / total_s, 3) if total_s else None,
    }
    return WindowScores(scores.numpy(), votes.numpy(), stats)
