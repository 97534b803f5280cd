"""Speed of ``jpseg synth`` against its budget (a minute per scene), with a stage breakdown (the
scan's sensor frames and TSDF integration per fused frame among them) and the vectorised grid
mesher side by side with a per-vertex Python loop.

    python benchmarks/synth_speed.py [--scenes 4] [--seed 0]

1. Runs the real command (``jpseg synth TMP --scenes N``, in a subprocess) with ``--workers 1`` and
   ``--workers 2`` and prints the time per scene, its ratio to the 60 s-per-scene budget, and the
   two runs' ratio.
2. Times the library's stages per scene: modelling the room, the scan (sensor frames, integration
   into the TSDF volume, and per fused frame; extraction, cleaning and decimation), annotation
   (label transfer and over-segmentation) and writing the files.
3. Meshes one wall-sized grid with ``jpseg.synth.meshing.plane`` and with a plain Python loop,
   checks that both give the same vertices and faces, and prints the speed ratio.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from jpseg.synth.dataset import room_kind, scene_id
from jpseg.synth.meshing import breakpoints, plane
from jpseg.synth.scene import generate_scene
from jpseg.synth.writer import write_scene

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from helpers import loop_plane  # noqa: E402 (the tests' reference: one vertex at a time)

BUDGET_PER_SCENE = 60.0


def timed_synth(out: Path, scenes: int, seed: int, workers: int) -> float:
    """Wall seconds of the real command (a subprocess) making ``scenes`` rooms into ``out``."""
    t0 = time.perf_counter()
    command = ["jpseg", "synth", str(out), "--scenes", str(scenes), "--seed", str(seed), "-q"]
    subprocess.run([sys.executable, "-m", *command, "--workers", str(workers)], check=True)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        seconds = {w: timed_synth(Path(tmp) / f"workers-{w}", args.scenes, args.seed, w) for w in (1, 2)}
        for workers, total in seconds.items():
            per = total / args.scenes
            print(
                f"jpseg synth --scenes {args.scenes} --workers {workers}: {total:.1f} s, {per:.2f} s per "
                f"scene = {per / BUDGET_PER_SCENE:.2f} x the budget of {BUDGET_PER_SCENE:.1f} s per scene"
            )
        print(f"--workers 2 against 1: {seconds[1] / seconds[2]:.2f}x as fast")

        stages: dict[str, float] = {}
        vertices = fused = 0
        n = min(args.scenes, 3)
        for i in range(n):
            scene = generate_scene(
                scene_id(i), room_kind(args.seed, i), np.random.default_rng([args.seed, i])
            )
            t0 = time.perf_counter()
            write_scene(Path(tmp) / "stages" / scene.scene_id, scene)
            for name, seconds in (scene.seconds | {"writing": time.perf_counter() - t0}).items():
                stages[name] = stages.get(name, 0.0) + seconds / n
            vertices += len(scene.vertices)
            fused += scene.fused / n
        print(
            f"per scene ({n} scenes, {vertices / n / 1e3:.0f}k vertices, {fused:.0f} frames fused): "
            + ", ".join(f"{name} {seconds:.1f} s" for name, seconds in stages.items())
        )
        print(
            f"per fused frame: sensor {stages['sensor'] / fused * 1e3:.0f} ms, "
            f"integration {stages['integration'] / fused * 1e3:.0f} ms"
        )

    origin, eu, ev = np.zeros(3), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    us, vs = breakpoints(6.0, 0.025), breakpoints(2.7, 0.025)
    t0 = time.perf_counter()
    fast = plane(origin, eu, ev, us, vs)
    t_fast = time.perf_counter() - t0
    t0 = time.perf_counter()
    points, faces = loop_plane(origin, eu, ev, us, vs)
    t_loop = time.perf_counter() - t0
    assert np.allclose(points, fast.points) and (np.sort(faces, 1) == np.sort(fast.faces, 1)).all()
    print(
        f"one {len(points)}-vertex wall grid: vectorised {t_fast * 1e3:.1f} ms, Python loop "
        f"{t_loop * 1e3:.1f} ms, "
        f"ratio {t_loop / t_fast:.0f}x"
    )


if __name__ == "__main__":
    main()
