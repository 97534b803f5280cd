"""Back-projection speed: the compiled accumulation vs the default network's forward pass and vs a direct
dense implementation (upsample to full resolution, normalise, scatter-add per pixel).

Targets (issue 5): per view, accumulation ≤ 25 % of the network's forward time and ≥ 10× faster
than dense, with equal results (≤ 1e-5 after the final normalisation); (issue 12) within 2× of the
memory-bound floor printed below. Everything is measured
side by side in one run (this machine's CPU time is shared and noisy), so read the ratios.

    .venv/bin/python benchmarks/backproject_speed.py [--views 6] [--width 640 --height 480]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from jpseg.image.accumulate import VertexAccumulator, finish
from jpseg.image.network import NetworkConfig, build_network, count_flops
from jpseg.io.scannet import scene_from_path
from jpseg.render.cameras import look_at
from jpseg.render.raycast import RayCaster
from jpseg.synth.dataset import SynthSettings, generate_dataset

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers import dense_view_sums  # noqa: E402 (the tests' reference)


def scene_mesh(path: str | None, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The mesh of a scene folder / mesh file, or of one freshly generated ScanNet-like scene."""
    if path is None:
        with tempfile.TemporaryDirectory(prefix="jpseg-bench-") as tmp:
            generate_dataset(Path(tmp), SynthSettings(scenes=1, seed=seed, fractions=(1.0, 0.0, 0.0)))
            mesh = scene_from_path(next(Path(tmp).glob("scans/scene*"))).read_mesh()
    else:
        mesh = scene_from_path(path).read_mesh()
    return mesh.vertices, mesh.faces


def random_pose(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """A camera inside the middle of the box ``lo..hi``, at 1.2–1.8 m, looking at a random point."""
    span = hi - lo
    eye = lo + span * rng.uniform((0.3, 0.3, 0.0), (0.7, 0.7, 0.0))
    eye[2] = lo[2] + rng.uniform(1.2, 1.8)
    target = lo + span * rng.uniform((0.0, 0.0, 0.1), (1.0, 1.0, 0.6))
    return look_at(eye, target)


def steal() -> int:
    with open("/proc/stat") as fh:
        return int(fh.readline().split()[8])


def copy_bandwidth(megabytes: int = 256, reps: int = 5) -> float:
    """Bytes per second of a large float32 copy (read + write counted), median of ``reps``."""
    src = np.ones(megabytes * 2**20 // 4, np.float32)
    dst = np.empty_like(src)
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        np.copyto(dst, src)
        times.append(time.perf_counter() - t)
    return 2 * src.nbytes / float(np.median(times))


def floor_bytes(
    h: int, w: int, low: tuple[int, int], seen: int, channels: int = 256, classes: int = 20
) -> int:
    """What one view's accumulation must move at the least: the hits read (triangle int64, bary
    3 float32 per pixel), the padded low-resolution features and probabilities read once, and
    every seen vertex's feature and probability row read and written once (float32)."""
    cells = (low[0] + 1) * (low[1] + 1)
    return h * w * (8 + 12) + cells * (channels + classes) * 4 + seen * (channels + classes) * 4 * 2


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--views", type=int, default=6)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scene", help="scene folder or mesh [one generated with jpseg.synth]")
    parser.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    args = parser.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    rng = np.random.default_rng(args.seed)
    torch.manual_seed(args.seed)
    vertices, faces = scene_mesh(args.scene, args.seed)
    lo, hi = vertices.min(0), vertices.max(0)
    w, h = args.width, args.height
    intrinsic = np.array([[577.87 * w / 640, 0, (w - 1) / 2], [0, 577.87 * w / 640, (h - 1) / 2], [0, 0, 1]])
    caster = RayCaster(vertices, faces)
    model = build_network(NetworkConfig.preset("small")).eval().to(memory_format=torch.channels_last)
    flops = count_flops(model, h, w)
    print(
        f"mesh: {len(vertices)} vertices, {len(faces)} faces; view {w}x{h}; small network "
        f"{flops / 1e9:.2f} GFLOPs per view; torch threads {torch.get_num_threads()}"
    )
    image = torch.randint(0, 256, (1, 3, h, w), dtype=torch.uint8).contiguous(
        memory_format=torch.channels_last
    )
    steal0 = time.time(), steal()
    t_net, t_acc, t_dense, t_cast, errors, seen = [], [], [], [], [], []
    acc = VertexAccumulator(len(vertices), faces, 256, 20)
    dense_sum = np.zeros((len(vertices), 256))
    with torch.inference_mode():
        model(image)  # warm-up
        for _ in range(args.views):
            pose = random_pose(rng, lo, hi)
            t0 = time.perf_counter()
            hits = caster.cast(intrinsic, pose, w, h)
            t1 = time.perf_counter()
            feats, logits = model(image)
            t2 = time.perf_counter()
            seen.append(acc.add(hits.triangle, hits.bary, feats[0], logits[0].softmax(0)))
            t3 = time.perf_counter()
            dense_sum += dense_view_sums(hits.triangle, hits.bary, faces, feats[0], len(vertices))
            t4 = time.perf_counter()
            t_cast.append(t1 - t0)
            t_net.append(t2 - t1)
            t_acc.append(t3 - t2)
            t_dense.append(t4 - t3)
    acc_f, _, counts = acc.result()
    dense_f = finish(dense_sum, np.zeros((len(vertices), 1)), counts)[0]

    def unit(x: np.ndarray) -> np.ndarray:
        return x / np.maximum(np.linalg.norm(x, axis=1, keepdims=True), 1e-30)

    errors = float(np.abs(unit(acc.features) - unit(dense_sum)).max())
    wall, st = time.time() - steal0[0], steal() - steal0[1]
    med = {
        k: float(np.median(v)) * 1000
        for k, v in {"cast": t_cast, "net": t_net, "acc": t_acc, "dense": t_dense}.items()
    }
    print(
        f"per view (median of {args.views}, ms): ray cast {med['cast']:.1f}, network forward "
        f"{med['net']:.1f}, accumulation {med['acc']:.1f}, dense reference {med['dense']:.1f}"
    )
    print(
        f"seen vertices: {int((counts > 0).sum())}; max |accumulated - dense| after normalisation: "
        f"{errors:.2e} "
        "(float16 outputs differ by "
        f"{np.abs(acc_f.astype(np.float32) - dense_f.astype(np.float32)).max():.1e})"
    )
    bandwidth = copy_bandwidth()
    seen_per_view = float(np.median(seen))
    low = (feats.shape[2], feats.shape[3])
    floor_ms = floor_bytes(h, w, low, int(seen_per_view)) / bandwidth * 1000
    print(
        f"memory-bound floor: {floor_bytes(h, w, low, int(seen_per_view)) / 1e6:.1f} MB per view "
        f"({seen_per_view:.0f} vertices seen) at {bandwidth / 1e9:.1f} GB/s copy bandwidth = {floor_ms:.1f} "
        "ms"
    )
    print(f"ratio accumulation / floor: {med['acc'] / floor_ms:.2f} (target <= 2)")
    print(f"ratio accumulation / network forward: {med['acc'] / med['net']:.3f} (target <= 0.25)")
    print(f"ratio dense / accumulation: {med['dense'] / med['acc']:.1f}x (target >= 10x)")
    print(f"CPU steal during the run: {st / max(wall, 1e-9):.1f} ticks/s (100 = one whole core)")


if __name__ == "__main__":
    main()
