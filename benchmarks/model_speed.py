"""Speed of the joint network on this CPU, per preset, side by side in one run.

For each preset (all inputs on: normals, scene encoder, 256-d image features): the forward pass of
one window with its scene sample (batch 1, inference), the share of it spent in the point ops
(FPS, ball query, 3-NN search), and one training step (forward, backward, Adam) at batch 1;
the network's FLOP count and the achieved GFLOP/s overall and in the MLP work (forward time minus
point ops), next to plain float32 and bfloat16 matmuls measured in the same run (a square one, and one
of a typical layer's shape). Then bf16
autocast: speed and agreement with float32.

    .venv/bin/python benchmarks/model_speed.py [--presets lite,paper,original] [--reps 2]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).parent))
from ops_speed import room_points, steal  # noqa: E402

from jpseg.points import layers, network, ops  # noqa: E402
from jpseg.train.points import weighted_loss  # noqa: E402

OP_NAMES = ("farthest_point_sample", "ball_query", "three_nn_weights")


class OpTimer:
    """Accumulates wall time spent inside the index-search ops while installed."""

    def __init__(self):
        self.seconds = 0.0
        self._orig = {}

    def __enter__(self):
        for name in OP_NAMES:
            fn = getattr(ops, name)
            self._orig[name] = fn

            def wrapped(*a, _fn=fn, **k):
                t = time.perf_counter()
                try:
                    return _fn(*a, **k)
                finally:
                    self.seconds += time.perf_counter() - t

            setattr(ops, name, wrapped)
        return self

    def __exit__(self, *exc):
        for name, fn in self._orig.items():
            setattr(ops, name, fn)


def matmul_gflops(dtype: torch.dtype, n: int = 2048, reps: int = 3, rows: int | None = None) -> float:
    """GFLOP/s of a (rows × n) @ (n × n) matmul (rows = n: a square one)."""
    rows = rows or n
    a, b = torch.randn(rows, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
    out = torch.empty(rows, n, dtype=dtype)
    torch.matmul(a, b, out=out)
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        torch.matmul(a, b, out=out)
        times.append(time.perf_counter() - t)
    return 2 * rows * n * n / statistics.median(times) / 1e9


def inputs(cfg: network.JointNetConfig, batch: int = 1):
    g = torch.Generator().manual_seed(0)
    xyz = torch.cat([room_points(cfg.num_points, (1.9, 1.9, 3.0), s) for s in range(batch)])
    sxyz = torch.cat([room_points(cfg.scene_points, (6.0, 5.0, 3.0), 10 + s) for s in range(batch)])
    return (
        xyz,
        torch.randn(batch, cfg.num_points, cfg.in_channels, generator=g),
        sxyz,
        torch.randn(batch, cfg.scene_points, cfg.in_channels, generator=g),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="lite,paper,original")
    ap.add_argument("--reps", type=int, default=2)
    args = ap.parse_args()
    s0 = steal()
    mm32 = matmul_gflops(torch.float32)
    mm16 = matmul_gflops(torch.bfloat16)
    layer = matmul_gflops(torch.float32, n=256, rows=65536)  # the shape of a typical shared-MLP layer
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} threads; matmul 2048³: float32 {mm32:.0f} "
        f"GFLOP/s, bfloat16 {mm16:.0f} GFLOP/s; float32 65536×256 @ 256×256 (a layer): {layer:.0f} GFLOP/s"
    )
    print("forward: the BatchNorm-folded inference copy, as jpseg predict runs it; step: training")
    print(
        f"{'preset':9s} {'params':>9s} {'GFLOP':>7s} {'fwd ms':>8s} {'ops %':>6s} {'GFLOP/s':>8s} "
        f"{'MLP GFLOP/s':>11s} {'/2048³':>6s} {'/layer':>6s} {'step ms':>8s} {'bf16 fwd ms':>11s} "
        f"{'bf16 agree':>10s}"
    )
    for name in args.presets.split(","):
        cfg = network.preset(name)
        torch.manual_seed(0)
        net = network.JointNet(cfg)
        flops = network.flop_count(cfg)
        params = network.parameter_counts(net)["total"]
        xyz, f, sx, sf = inputs(cfg)
        fast = net.eval().folded()
        fwd, op_s = [], []
        with torch.no_grad():
            fast(xyz, f, sx, sf)
            for _ in range(args.reps):
                with OpTimer() as timer:
                    t = time.perf_counter()
                    ref = fast(xyz, f, sx, sf)
                    fwd.append(time.perf_counter() - t)
                op_s.append(timer.seconds)
            bf = []
            for _ in range(args.reps):
                t = time.perf_counter()
                with torch.autocast("cpu", dtype=torch.bfloat16):
                    out16 = fast(xyz, f, sx, sf)
                bf.append(time.perf_counter() - t)
        agree = (out16.float().argmax(-1) == ref.argmax(-1)).float().mean().item()
        t_fwd, t_ops, t_bf = statistics.median(fwd), statistics.median(op_s), statistics.median(bf)
        net.train()
        opt = torch.optim.Adam(net.parameters(), lr=1e-3)
        labels = torch.randint(0, 20, (1, cfg.num_points))
        weights = torch.ones(1, cfg.num_points)
        steps = []
        for _ in range(args.reps):
            t = time.perf_counter()
            loss = weighted_loss(net(xyz, f, sx, sf), labels, weights)
            opt.zero_grad()
            loss.backward()
            opt.step()
            steps.append(time.perf_counter() - t)
        mlp_rate = flops / max(t_fwd - t_ops, 1e-9) / 1e9
        print(
            f"{name:9s} {params:9,d} {flops / 1e9:7.2f} {t_fwd * 1e3:8.0f} {100 * t_ops / t_fwd:6.1f} "
            f"{flops / t_fwd / 1e9:8.1f} {mlp_rate:11.1f} {mlp_rate / mm32:6.2f} {mlp_rate / layer:6.2f} "
            f"{statistics.median(steps) * 1e3:8.0f} {t_bf * 1e3:11.0f} {agree:10.4f}"
        )
    s1 = steal()
    print(
        f"BN eps {layers.BN_EPS}; CPU steal during the run "
        f"{100 * (s1[0] - s0[0]) / max(1, s1[1] - s0[1]):.1f} %"
    )


if __name__ == "__main__":
    main()
