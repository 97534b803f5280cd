"""Time and peak memory of `jpseg predict` against the vertex count: the bundled example room
subdivided (each step splits every triangle in four, so about 4x the vertices, the colours
interpolated; the last step splits only as many triangles as bring it to ``--max-vertices``)
from 39 k to 10 M vertices, each size predicted from scratch in a subprocess of its
own (bare mesh, bundled weights, default options), with the slope between sizes in KB and in
microseconds a vertex.

    .venv/bin/python benchmarks/predict_scale.py [--max-vertices 10000000] [--work DIR] [--keep]

The subdivided meshes are kept in ``--work`` (made once; about 230 MB at 10 M vertices). Peak
memory is the child's maximum resident set (``getrusage``), which counts everything the process
touched: Python, torch, the meshes and the features (and what its parent held when it forked:
this script keeps itself small). Run with nothing else on the machine.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import shutil
import subprocess
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from jpseg.io.mesh import ply_fields, read_mesh, vertex_count, write_ply  # noqa: E402

EXAMPLE = ROOT / "examples" / "scene1000_00" / "scene1000_00_vh_clean_2.ply"


def subdivide(
    vertices: np.ndarray, faces: np.ndarray, colors: np.ndarray, count: int | None = None
) -> tuple[np.ndarray, ...]:
    """Split each triangle in four at its edges' midpoints (a shared edge gets one new vertex,
    coloured as the mean of its ends); with ``count``, only the first ``count`` triangles (their
    neighbours keep their edges whole: T-junctions, where the new vertex lies on the old edge)."""
    rest = faces[count:] if count is not None else faces[:0]
    faces = faces[:count]
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    mid = len(vertices) + inverse.reshape(-1, 3).astype(np.int64)
    v = np.concatenate([vertices, (vertices[unique[:, 0]] + vertices[unique[:, 1]]) / 2])
    c = np.concatenate(
        [colors, ((colors[unique[:, 0]].astype(np.uint16) + colors[unique[:, 1]]) // 2).astype(np.uint8)]
    )
    a, b, d = faces[:, 0], faces[:, 1], faces[:, 2]
    m01, m12, m20 = mid[:, 0], mid[:, 1], mid[:, 2]
    f = np.concatenate(
        [np.stack(t, 1) for t in ((a, m01, m20), (m01, b, m12), (m20, m12, d), (m01, m12, m20))] + [rest]
    )
    return v.astype(np.float32), f.astype(np.int32), c


def meshes(work: Path, max_vertices: int) -> list[Path]:
    """The example room, its subdivisions up to ``max_vertices``, and last the largest of them
    partly subdivided again to about ``max_vertices`` (each made once)."""
    paths = [EXAMPLE]
    for level in range(1, 8):
        path = work / f"room_sub{level}.ply"
        if not path.is_file():
            m = read_mesh(paths[-1])
            if len(m.vertices) + 1.5 * len(m.faces) > max_vertices:
                break
            v, f, c = subdivide(m.vertices, m.faces, m.colors)
            write_ply(path, ply_fields(v, c), f)
        elif vertex_count(path) > max_vertices:
            break
        paths.append(path)
    top = work / f"room_top{max_vertices}.ply"
    if not top.is_file():
        m = read_mesh(paths[-1])
        count = int((max_vertices - len(m.vertices)) / 1.5)  # each split triangle adds about 1.5 vertices
        if count < 1000:
            return paths
        v, f, c = subdivide(m.vertices, m.faces, m.colors, min(count, len(m.faces)))
        write_ply(top, ply_fields(v, c), f)
    return [*paths, top]


def run_predict(mesh: Path, out: Path) -> tuple[float, int]:
    """Seconds and peak resident bytes of one `jpseg predict` in a fresh subprocess."""
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-m", "jpseg", "predict", str(mesh), "--out", str(out), "--quiet", "--json"]
    err = out.with_suffix(".stderr")
    err.parent.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with open(err, "wb") as fh:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=fh)
        _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - start
    if os.waitstatus_to_exitcode(status):
        sys.exit(f"predict failed on {mesh}: {err.read_text().strip()}")
    return seconds, usage.ru_maxrss * 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--max-vertices", type=int, default=10_000_000, help="The largest size (about).")
    ap.add_argument("--work", type=Path, default=Path("/tmp/jpseg-predict-scale"))
    ap.add_argument("--keep", action="store_true", help="Keep the predictions under --work.")
    ap.add_argument("--json", type=Path, help="Also write the rows to this JSON file.")
    args = ap.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    rows = []
    print(f"{'vertices':>10} {'seconds':>8} {'peak GB':>8} {'KB/vertex':>10} {'us/vertex':>10}")
    # the meshes are made in a process of their own: a child's peak resident set (ru_maxrss) starts
    # from its parent's at the fork, so this process must stay small
    with ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")) as pool:
        paths = pool.submit(meshes, args.work, args.max_vertices).result()
    for mesh in paths:
        n = vertex_count(mesh)
        seconds, peak = run_predict(mesh, args.work / "out")
        rows.append({"mesh": mesh.name, "vertices": n, "seconds": round(seconds, 2), "peak_bytes": peak})
        slope = ""
        if len(rows) > 1:
            a, b = rows[-2], rows[-1]
            dn = b["vertices"] - a["vertices"]
            slope = (
                f"{(b['peak_bytes'] - a['peak_bytes']) / dn / 1000:10.2f} "
                f"{(b['seconds'] - a['seconds']) / dn * 1e6:10.2f}"
            )
        print(f"{n:10d} {seconds:8.1f} {peak / 2**30:8.2f} {slope}", flush=True)
    if len(rows) > 1:
        first, last = rows[0], rows[-1]
        dn = last["vertices"] - first["vertices"]
        print(
            f"overall slope {first['vertices']} -> {last['vertices']} vertices: "
            f"{(last['peak_bytes'] - first['peak_bytes']) / dn / 1000:.2f} KB and "
            f"{(last['seconds'] - first['seconds']) / dn * 1e6:.2f} us a vertex"
        )
    if not args.keep:
        shutil.rmtree(args.work / "out", ignore_errors=True)
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
