"""Speed of jpseg predict's point stage on a ~150k-vertex generated scene, side by side in one run.

For each preset (random weights: the timing does not depend on their values): the sliding window
with the scene encoder run once per scene (jpseg) against once per window (the original code),
the latter timed on ``--sample-windows`` windows and scaled to the scene's window count; windows/s,
seconds, and the achieved GFLOP/s next to a plain float32 matmul measured in the same run. Then,
if the package holds bundled weights, the whole bare-mesh pipeline (`jpseg predict scene.ply`:
render, back-projection, point network) in subprocesses, with one turn of the scene and with the
rotations the bundled weights ask for, alternately twice, with the ratio and peak memory.

    .venv/bin/python benchmarks/predict_speed.py [--presets paper,lite] [--scene MESH_OR_FOLDER] [--bf16]
"""

from __future__ import annotations

import argparse
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from model_speed import matmul_gflops  # noqa: E402
from ops_speed import steal  # noqa: E402

from jpseg.geometry import vertex_normals  # noqa: E402
from jpseg.io.scannet import scene_from_path  # noqa: E402
from jpseg.points.network import JointNet, flop_count, preset  # noqa: E402
from jpseg.points.window import WindowSettings, plan_chunks, sliding_window  # noqa: E402
from jpseg.weights import BUNDLED_POINTS, bundled_weights  # noqa: E402

#: the whole pipeline, timed side by side: the bundled joint weights on the scene as given, and as
#: they run by default (the scene turned 4 times, every turn voting)
PIPELINES = {"one turn": ["--rotations", "1"], "default": []}


def generated_scene(tmp: Path) -> Path:
    """The generated scene (of 6, seed 0) whose vertex count is closest to 150k."""
    subprocess.run(
        [
            sys.executable,
            "-m",
            "jpseg",
            "synth",
            str(tmp / "data"),
            "--scenes",
            "6",
            "--seed",
            "0",
            "--quiet",
        ],
        check=True,
    )
    folders = sorted(p for p in (tmp / "data" / "scans").iterdir() if p.is_dir())
    return min(folders, key=lambda f: abs(scene_from_path(f).read_mesh().num_vertices - 150_000))


def per_window_seconds(net: JointNet, xyz: np.ndarray, feats: np.ndarray, windows: int) -> float:
    """Seconds per window when every window draws and encodes its own scene sample (the original)."""
    cfg = net.config
    net = net.folded()  # as sliding_window runs it
    rng = np.random.default_rng(0)
    chunks, _ = plan_chunks(xyz, cfg.num_points, WindowSettings(), rng)
    x, f = torch.from_numpy(xyz), torch.from_numpy(feats)
    start = time.perf_counter()
    with torch.inference_mode():
        for c in chunks[:windows]:
            pick = torch.from_numpy(rng.integers(len(xyz), size=cfg.scene_points))
            scene = net.encode_scene(x[pick][None], f[pick][None])
            idx = torch.from_numpy(c.points)[None]
            net.forward_window(x[idx], f[idx], scene)
    return (time.perf_counter() - start) / min(windows, len(chunks))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--presets", default="paper,lite")
    ap.add_argument("--scene", type=Path, help="A mesh or scene folder [a generated ~150k-vertex scene].")
    ap.add_argument("--sample-windows", type=int, default=6)
    ap.add_argument("--bf16", action="store_true", help="Also run each preset with --bf16.")
    args = ap.parse_args()
    torch.manual_seed(0)
    s0 = steal()
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = Path(tmpdir)
        ref = scene_from_path(args.scene or generated_scene(tmp))
        mesh = ref.read_mesh()
        print(
            f"scene {ref.id}: {mesh.num_vertices:,} vertices, {len(mesh.faces):,} faces; "
            f"torch threads {torch.get_num_threads()}"
        )
        normals = vertex_normals(mesh.vertices, mesh.faces)
        rng = np.random.default_rng(0)
        image = rng.normal(size=(mesh.num_vertices, 256)).astype(np.float32)
        image /= np.linalg.norm(image, axis=1, keepdims=True)
        feats = np.concatenate([normals, image], axis=1)
        mm = matmul_gflops(torch.float32)
        print(f"plain float32 matmul: {mm:.0f} GFLOP/s")
        print(
            f"{'preset':8} {'windows':>7} {'inputs':>6} {'once/scene s':>12} {'win/s':>6} {'GFLOP/s':>7} "
            f"{'once/window s':>13} {'ratio':>6}"
        )
        for name in args.presets.split(","):
            net = JointNet(preset(name)).eval()
            result = sliding_window(net, mesh.vertices, feats, WindowSettings())
            st = result.stats
            scene_flops = flop_count(net.config) - flop_count(replace(net.config, use_scene=False))
            total_flops = st["network_inputs"] * (flop_count(net.config) - scene_flops) + scene_flops
            per_win = per_window_seconds(net, mesh.vertices, feats, args.sample_windows)
            original = per_win * st["network_inputs"]
            print(
                f"{name:8} {st['windows']:7d} {st['network_inputs']:6d} {st['seconds']:12.1f} "
                f"{st['windows_per_second']:6.2f} {total_flops / st['seconds'] / 1e9:7.1f} {original:13.1f} "
                f"{original / st['seconds']:5.1f}x"
            )
            if args.bf16:
                fast = sliding_window(net, mesh.vertices, feats, WindowSettings(bf16=True))
                agree = (fast.scores.argmax(1) == result.scores.argmax(1)).mean()
                sec = fast.stats["seconds"]
                print(
                    f"{name + ' bf16':16} {st['network_inputs']:6d} {sec:12.1f} "
                    f"{fast.stats['windows_per_second']:6.2f} "
                    f"{total_flops / sec / 1e9:7.1f}  (labels agree with float32 on {100 * agree:.2f} %)"
                )
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
        print(f"peak memory of this process: {peak:.2f} GB; uncovered vertices: {st['uncovered_vertices']}")
        try:
            bundled_weights(BUNDLED_POINTS)
        except Exception as exc:
            print(f"whole pipeline: skipped ({exc})")
        else:
            bare = tmp / f"{ref.id}.ply"
            shutil.copy(ref.mesh_path, bare)
            best: dict[str, float] = {}
            for run, (name, extra) in enumerate(2 * list(PIPELINES.items())):
                t = time.perf_counter()
                out = tmp / f"out{run}"  # (fresh: every run renders and back-projects)
                cmd = [sys.executable, "-m", "jpseg", "predict", str(bare), "--out", str(out), "--quiet"]
                subprocess.run(cmd + extra, check=True)
                best[name] = min(best.get(name, np.inf), time.perf_counter() - t)
            child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024**2
            once, default = best.values()
            print(
                f"whole bare-mesh pipeline with the bundled weights, best of two: one turn {once:.1f} s, "
                f"the rotations they record (the default) {default:.1f} s: {default / once:.2f}x; "
                f"peak memory {child:.2f} GB"
            )
    s1 = steal()
    print(f"CPU steal during the run: {100 * (s1[0] - s0[0]) / max(s1[1] - s0[1], 1):.1f} %")


if __name__ == "__main__":
    main()
