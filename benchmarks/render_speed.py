"""jpseg render speed, measured side by side on one generated scene.

    python benchmarks/render_speed.py [--scene DIR] [--views 8] [--repeats 3] [--simple 100]

1. One full 640x480 view (rays, cast, colour, label, depth) against the bare ``cast_rays`` of the
   same precomputed rays, interleaved view by view; also with the JPEG/PNG encoding and writing.
2. The whole synthetic stage (2700 candidates scored at 1/4 size, greedy coverage, the chosen
   views rendered and written) against a simple per-view implementation with no reduced-size
   scoring: every candidate rendered at full size (rays, cast, images), as the reference did.
   The simple one is timed on ``--simple`` evenly spaced candidates and scaled to 2700.
3. Selection quality on those candidates: greedy on full-size visibility vs greedy on 1/4-size
   visibility with each pick's full-size view counted (what jpseg render does) vs 1/4-size alone,
   all measured at full size.

Without ``--scene`` it generates 8 scenes with ``jpseg synth`` (seed 0) in a temporary folder and
takes the one closest to 150 k vertices (scene1004_00, 167,912 vertices). Timings on a shared
machine are noisy; compare the ratios, which are measured in the same run.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d.core as o3c

from jpseg.io.scannet import SceneRef, scene_from_path
from jpseg.render.cameras import scan_camera, stored_pose, synthetic_poses
from jpseg.render.coverage import VertexMarker, greedy_coverage, score_candidates
from jpseg.render.images import Shader
from jpseg.render.options import RenderOptions
from jpseg.render.raycast import RayCaster, pinhole_rays
from jpseg.render.views import write_view
from jpseg.stages.render import run as render_scene


def pick_scene(target: int = 150_000) -> tuple[SceneRef, Path]:
    from jpseg.synth.dataset import SynthSettings, generate_dataset

    root = Path(tempfile.mkdtemp(prefix="jpseg-render-bench-"))
    generate_dataset(root / "data", SynthSettings(scenes=8, seed=0))
    scenes = [scene_from_path(p) for p in sorted((root / "data").glob("scans/scene*"))]
    sizes = [s.read_mesh().num_vertices for s in scenes]
    return scenes[int(np.argmin([abs(n - target) for n in sizes]))], root


def median_ms(values: list[float]) -> float:
    return 1000 * float(np.median(values))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", type=Path, help="A scene folder (default: a generated one).")
    parser.add_argument("--views", type=int, default=8, help="Views in the per-view comparison.")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--simple", type=int, default=100, help="Candidates the simple version renders.")
    args = parser.parse_args()
    if args.scene:
        scene, tmp = scene_from_path(args.scene), Path(tempfile.mkdtemp(prefix="jpseg-render-bench-"))
    else:
        scene, tmp = pick_scene()
    mesh = scene.read_mesh()
    labels = scene.ground_truth() if scene.has_ground_truth() else None
    print(
        f"scene {scene.id}: {mesh.num_vertices} vertices, {len(mesh.faces)} faces; "
        f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs"
    )
    caster = RayCaster(mesh.vertices, mesh.faces)
    camera = scan_camera(scene)
    k, w, h = camera.intrinsic, camera.width, camera.height
    candidates = np.array(
        [stored_pose(p) for p in synthetic_poses(mesh.vertices, scene.axis_alignment()).poses]
    )
    scores = score_candidates(caster, k, candidates, w, h, scale=8)
    valid = np.flatnonzero(scores.valid)
    poses = candidates[valid[np.linspace(0, len(valid) - 1, args.views).astype(int)]]
    shader = Shader(mesh.faces, mesh.colors, labels)
    out = tmp / "views"

    # 1. one view, interleaved
    bare, full, written = [], [], []
    caster.cast_rays(pinhole_rays(k, poses[0], w, h))  # builds the BVH
    for _ in range(args.repeats):
        for i, pose in enumerate(poses):
            tensor = o3c.Tensor.from_numpy(pinhole_rays(k, pose, w, h))
            t0 = time.perf_counter()
            caster._scene.cast_rays(tensor)
            t1 = time.perf_counter()
            rays = pinhole_rays(k, pose, w, h)
            images = shader.shade(caster.cast_rays(rays), rays[..., 3:])
            t2 = time.perf_counter()
            write_view(out, f"{i:06d}", pose, images)
            t3 = time.perf_counter()
            bare.append(t1 - t0)
            full.append(t2 - t1)
            written.append(t3 - t1)
    print(f"\n1. one {w}x{h} view, median of {len(bare)}:")
    print(f"   bare cast_rays                      {median_ms(bare):7.1f} ms")
    print(
        f"   rays + cast + colour/label/depth    {median_ms(full):7.1f} ms   ratio "
        f"{np.median(full) / np.median(bare):.2f}"
    )
    print(
        f"   ... + encode and write 4 files      {median_ms(written):7.1f} ms   ratio "
        f"{np.median(written) / np.median(bare):.2f}"
    )

    # 2. the synthetic stage vs the simple per-view version
    t0 = time.perf_counter()
    result = render_scene(scene, tmp / "out", RenderOptions(), force=True)
    ours = time.perf_counter() - t0
    subset = np.linspace(0, len(candidates) - 1, args.simple).astype(int)
    marker = VertexMarker(mesh.faces, mesh.num_vertices)
    full_seen = []
    t0 = time.perf_counter()
    for pose in candidates[subset]:
        rays = pinhole_rays(k, pose, w, h)
        hits = caster.cast_rays(rays)
        shader.shade(hits, rays[..., 3:])
        ok = (hits.depth > 0.5).mean() > 0.5
        full_seen.append(marker.seen(hits) if ok else np.zeros(0, np.int32))
    per_candidate = (time.perf_counter() - t0) / len(subset)
    per_write = np.median(written) - np.median(full)
    simple = per_candidate * len(candidates) + per_write * result.stats["views"]
    print(
        f"\n2. synthetic stage ({len(candidates)} candidates, {result.stats['views']} views chosen, "
        f"coverage {100 * result.stats['coverage']:.1f} %):"
    )
    print(f"   jpseg render (1/4-size scoring)     {ours:7.1f} s")
    print(
        f"   simple: every candidate full size   {simple:7.1f} s   (scaled from {len(subset)})   ratio "
        f"{simple / ours:.1f}x"
    )

    # 3. selection quality on the subset
    coarse = score_candidates(caster, k, candidates[subset], w, h, scale=4)

    def full_coverage(order: list[int]) -> float:
        seen = np.zeros(mesh.num_vertices, bool)
        for i in order:
            seen[full_seen[i]] = True
        return float(seen.mean())

    rows = {
        "full-size visibility (reference)": greedy_coverage(full_seen, mesh.num_vertices)[0],
        "1/4-size, picks counted at full size": greedy_coverage(
            coarse.seen, mesh.num_vertices, reveal=lambda i, gain: full_seen[i]
        )[0],
        "1/4-size only": greedy_coverage(coarse.seen, mesh.num_vertices)[0],
    }
    print(f"\n3. greedy on {len(subset)} candidates, coverage measured at full size:")
    for label, order in rows.items():
        print(f"   {label:38s} {len(order):4d} views   coverage {100 * full_coverage(order):.2f} %")


if __name__ == "__main__":
    main()
