"""Speed of jpseg's point ops against naive pure-torch references, side by side in one run.

For each op at the paper's sizes (a window of 8192 points, a scene sample of 16384), on points
sampled from the surfaces of a room-like box: jpseg's native CPU path, its torch path (what CUDA
runs), and the tests' plain reference (``tests/helpers.py``: dense distances + sort, or the FPS
loop), with the ratio naive / jpseg and
whether the results are equal. CPU steal during the run is printed, since the machine is shared.

    .venv/bin/python benchmarks/ops_speed.py [--reps 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

from jpseg.points import ops

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers import brute_fps, dense_ball_query, dense_three_nn  # noqa: E402 (the tests' references)


def room_points(n: int, size: tuple[float, float, float], seed: int) -> torch.Tensor:
    """n points on the floor and walls of a box of the given size, in random order, (1, n, 3)."""
    rng = np.random.default_rng(seed)
    p = rng.random((n, 3)) * size
    face = rng.integers(0, 5, n)
    p[face == 0, 2] = 0.0
    p[face == 1, 0] = 0.0
    p[face == 2, 1] = 0.0
    p[face == 3, 0] = size[0]
    p[face == 4, 1] = size[1]
    return torch.tensor(p[None] + rng.normal(0, 0.003, (1, n, 3)), dtype=torch.float32)


def timed(fn, reps: int):
    out = fn()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times), out


def steal() -> tuple[int, int]:
    with open("/proc/stat") as fh:
        v = [int(x) for x in fh.readline().split()[1:]]
    return v[7], sum(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    args = ap.parse_args()
    torch.manual_seed(0)
    s0 = steal()
    rows = []
    window = room_points(8192, (1.9, 1.9, 3.0), 0)
    scene = room_points(16384, (6.0, 5.0, 3.0), 1)
    for name, cloud, m in (("FPS 8192→1024", window, 1024), ("FPS 16384→4096", scene, 4096)):
        t_nat, i_nat = timed(lambda c=cloud, m=m: ops.farthest_point_sample(c, m), args.reps)
        start = int(i_nat[0, 0])
        t_tor, i_tor = timed(lambda c=cloud, m=m: ops.farthest_point_sample(c, m, backend="torch"), 1)
        t_ref, picked = timed(lambda c=cloud, m=m, s=start: brute_fps(c[0].double().numpy(), m, s), 1)
        i_ref = torch.tensor([picked])
        rows.append((name, t_nat, t_tor, t_ref, torch.equal(i_nat, i_ref) and torch.equal(i_tor, i_ref)))
    for name, cloud, m, r in (
        ("ball query 1024 c / 8192 p, r 0.1, k 32", window, 1024, 0.1),
        ("ball query 4096 c / 16384 p, r 0.4, k 32", scene, 4096, 0.4),
    ):
        centres = ops.gather(cloud, ops.farthest_point_sample(cloud, m))
        t_nat, b_nat = timed(lambda c=cloud, x=centres, r=r: ops.ball_query(c, x, r, 32), args.reps)
        t_tor, b_tor = timed(lambda c=cloud, x=centres, r=r: ops.ball_query(c, x, r, 32, backend="torch"), 1)
        t_ref, b_ref = timed(lambda c=cloud, x=centres, r=r: dense_ball_query(c, x, r, 32), 1)
        same = torch.equal(b_nat, b_tor)
        ref_rows = (b_nat == b_ref).all(-1).float().mean().item()
        rows.append((name + f" (naive rows equal: {ref_rows:.4f})", t_nat, t_tor, t_ref, same))
    for name, cloud, m in (
        ("3-NN interp 8192 ← 1024, C 128", window, 1024),
        ("3-NN interp 16384 ← 4096, C 128", scene, 4096),
    ):
        source = ops.gather(cloud, ops.farthest_point_sample(cloud, m))
        feats = torch.randn(1, m, 128)

        def jp(c=cloud, s=source, f=feats, backend="auto"):
            i, w = ops.three_nn_weights(c, s, backend=backend)
            return i, ops.interpolate(f, i, w)

        t_nat, (i_nat, f_nat) = timed(jp, args.reps)
        t_tor, (i_tor, f_tor) = timed(lambda: jp(backend="torch"), 1)
        t_ref, (i_ref, f_ref) = timed(lambda c=cloud, s=source, f=feats: dense_three_nn(c, s, f), 1)
        diff = (f_nat - f_ref).abs().max().item()
        same = torch.equal(i_nat, i_tor) and torch.equal(f_nat, f_tor) and torch.equal(i_nat, i_ref)
        rows.append((name + f" (max |Δ| vs naive {diff:.1e})", t_nat, t_tor, t_ref, same))
    s1 = steal()
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; "
        f"CPU steal during the run {100 * (s1[0] - s0[0]) / max(1, s1[1] - s0[1]):.1f} %"
    )
    print(f"{'op':62s} {'native ms':>10s} {'torch ms':>10s} {'naive ms':>10s} {'naive/native':>12s}  equal")
    for name, a, b, c, eq in rows:
        print(f"{name:62s} {a * 1e3:10.1f} {b * 1e3:10.1f} {c * 1e3:10.1f} {c / a:12.1f}  {eq}")


if __name__ == "__main__":
    main()
