"""How close generated rooms look to real ScanNet scans: colour, colour noise and geometry statistics
beside the real ones (``shared/reference/real_scan_appearance.md`` defines them; its real values
are the constants below).

    python benchmarks/synth_appearance.py [--scenes 12] [--seed 777]     # a fresh corpus
    python benchmarks/synth_appearance.py --data DATA_ROOT               # an existing corpus
    python benchmarks/synth_appearance.py --data DATA_ROOT --real SCENE_DIR ...   # real scans too

Each statistic is computed per room; the table prints the pooled real value and the real scenes'
range (from the reference), then the generated rooms' median and p10–p90 over rooms, and, with
``--real``, the value of each real scene given (measured here with the same code, so the two
columns can be checked against each other). Wall and floor statistics use the vertices' own
nyu40 labels (``_vh_clean_2.labels.ply``).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from jpseg.io.mesh import read_mesh

WALL, FLOOR = 1, 2
#: statistic -> (real pooled, lowest and highest of the three real scenes), from the reference.
REAL = {
    "S mean": (0.290, 0.222, 0.368),
    "S median": (0.259, 0.188, 0.376),
    "near-grey share (S < 0.1)": (0.139, 0.026, 0.186),
    "V mean": (0.492, 0.479, 0.499),
    "V p10": (0.145, 0.133, 0.169),
    "V p90": (0.867, 0.804, 0.910),
    "clipped share": (0.0046, 0.0036, 0.0056),
    "wall V median": (0.58, 0.45, 0.78),
    "wall V p10": (0.196, 0.149, 0.325),
    "wall S median": (0.22, 0.17, 0.40),
    "cast R/G": (1.120, 1.090, 1.170),
    "cast B/G": (0.846, 0.786, 0.880),
    "1-ring |dRGB| median": (7.00, 4.71, 11.33),
    "1-ring |dRGB| p90": (27.44, 19.47, 33.67),
    "edge jump > 40 share": (0.0879, 0.0445, 0.1406),
    "wall |dRGB| within 25 cm, median": (21.29, 16.67, 25.72),
    "wall roughness 20-NN (mm)": (2.51, 1.82, 5.19),
    "wall roughness 25 cm ball (mm)": (8.95, 7.17, 11.26),
    "floor roughness 25 cm ball (mm)": (4.27, 3.22, 5.57),
    "edge length p90/p10": (4.83, 2.90, 3.12),
    "vertices outside the largest component (%)": (4.93, 0.0, 9.25),
    # the structure of a fused reconstruction (issue 32: three real scans, their range; no pooled value)
    "vertices in the largest component (%)": (95.07, 91.0, 100.0),
    "connected pieces": (float("nan"), 1.0, 5.0),
    "area facing down > 5 cm above the floor (%)": (float("nan"), 1.7, 6.7),
}
#: statistics of the structure (whose medians version 7 must bring into the real range)
STRUCTURE = (
    "vertices in the largest component (%)",
    "connected pieces",
    "edge length p90/p10",
    "area facing down > 5 cm above the floor (%)",
)
QUERIES = 5000  # query vertices per class and room (a seeded subset)


def edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (E, 2) of non-degenerate triangles."""
    f = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 0] != faces[:, 2])]
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def ring_mean(values: np.ndarray, e: np.ndarray, n: int) -> np.ndarray:
    """Per vertex, the mean of ``values`` (one per edge) over its edges (NaN without edges)."""
    total = np.bincount(e.ravel(), np.repeat(values, 2), n)
    count = np.bincount(e.ravel(), minlength=n)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def plane_rms(
    xyz: np.ndarray, tree: cKDTree, queries: np.ndarray, *, k: int | None = None, radius: float | None = None
) -> np.ndarray:
    """RMS distance of each query's neighbourhood (k nearest or within ``radius``, at least 6
    points) to its least-squares plane, in mm."""
    out = []
    groups = tree.query(xyz[queries], k)[1] if k else tree.query_ball_point(xyz[queries], radius)
    for g in groups:
        if len(g) < 6:
            continue
        p = xyz[np.asarray(g)]
        out.append(np.sqrt(max(np.linalg.eigvalsh(np.cov((p - p.mean(0)).T, bias=True))[0], 0.0)) * 1000)
    return np.array(out)


def down_facing(xyz: np.ndarray, faces: np.ndarray, floor: np.ndarray) -> float:
    """Share (%) of the surface area facing down (normal z < -0.7) whose centre lies more than
    5 cm above the floor level (the 2nd percentile of the floor vertices' z; z is up)."""
    cross = np.cross(xyz[faces[:, 1]] - xyz[faces[:, 0]], xyz[faces[:, 2]] - xyz[faces[:, 0]])
    area = np.linalg.norm(cross, axis=1) / 2
    nz = cross[:, 2] / np.maximum(2 * area, 1e-12)
    z0 = np.percentile(xyz[floor, 2], 2) if floor.sum() else xyz[:, 2].min()
    above = xyz[faces].mean(axis=1)[:, 2] - z0 > 0.05
    return float(100 * area[(nz < -0.7) & above].sum() / max(area.sum(), 1e-12))


def measure(mesh_path: Path, labels: np.ndarray, seed: int = 0) -> dict[str, float]:
    """The statistics of one scene (see :data:`REAL` for the names)."""
    mesh = read_mesh(mesh_path)
    rgb, xyz, n = mesh.colors.astype(np.float64), mesh.vertices.astype(np.float64), mesh.num_vertices
    hsv = cv2.cvtColor(mesh.colors.reshape(-1, 1, 3), cv2.COLOR_RGB2HSV).reshape(-1, 3) / 255.0
    s, v = hsv[:, 1], hsv[:, 2]
    wall, floor = labels == WALL, labels == FLOOR
    e = edges(mesh.faces)
    diff = np.abs(rgb[e[:, 0]] - rgb[e[:, 1]])
    ring = ring_mean(diff.mean(1), e, n)
    length = np.linalg.norm(xyz[e[:, 0]] - xyz[e[:, 1]], axis=1)
    used = np.unique(mesh.faces)
    graph = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp[used])
    rng = np.random.default_rng(seed)
    out = {
        "S mean": s.mean(),
        "S median": np.median(s),
        "near-grey share (S < 0.1)": (s < 0.1).mean(),
        "V mean": v.mean(),
        "V p10": np.percentile(v, 10),
        "V p90": np.percentile(v, 90),
        "clipped share": (mesh.colors.max(1) == 255).mean(),
        "cast R/G": rgb[:, 0].mean() / rgb[:, 1].mean(),
        "cast B/G": rgb[:, 2].mean() / rgb[:, 1].mean(),
        "1-ring |dRGB| median": np.nanmedian(ring),
        "1-ring |dRGB| p90": np.nanpercentile(ring, 90),
        "edge jump > 40 share": (diff.max(1) > 40).mean(),
        "edge length p90/p10": np.percentile(length, 90) / np.percentile(length, 10),
        "vertices outside the largest component (%)": 100 * (1 - sizes.max() / len(used)),
        "vertices in the largest component (%)": 100 * sizes.max() / len(used),
        "connected pieces": int((sizes > 0).sum()),
        "area facing down > 5 cm above the floor (%)": down_facing(xyz, mesh.faces, floor),
    }
    if wall.sum() >= 200:
        w = np.flatnonzero(wall)
        tree = cKDTree(xyz[w])
        q = rng.choice(len(w), min(QUERIES, len(w)), replace=False)
        near = tree.query_ball_point(xyz[w][q], 0.25)
        out["wall V median"], out["wall V p10"] = np.median(v[w]), np.percentile(v[w], 10)
        out["wall S median"] = np.median(s[w])
        out["wall |dRGB| within 25 cm, median"] = np.median(
            [np.abs(rgb[w][g] - rgb[w][i]).mean() for i, g in zip(q, near, strict=True) if len(g) > 1]
        )
        out["wall roughness 20-NN (mm)"] = np.median(plane_rms(xyz[w], tree, q, k=20))
        out["wall roughness 25 cm ball (mm)"] = np.median(plane_rms(xyz[w], tree, q[:1000], radius=0.25))
    if floor.sum() >= 200:
        f = np.flatnonzero(floor)
        q = rng.choice(len(f), min(1000, len(f)), replace=False)
        out["floor roughness 25 cm ball (mm)"] = np.median(plane_rms(xyz[f], cKDTree(xyz[f]), q, radius=0.25))
    return {k: float(val) for k, val in out.items()}


def scene_files(root: Path) -> list[tuple[Path, Path]]:
    """(mesh, labels.ply) of every scene folder in a corpus (directly or under ``scans/``)."""
    labels = sorted(root.glob("*/*_vh_clean_2.labels.ply")) + sorted(
        root.glob("scans/*/*_vh_clean_2.labels.ply")
    )
    return [(p.with_name(p.name.replace(".labels.ply", ".ply")), p) for p in labels]


def within(value: float, lo: float, hi: float) -> bool:
    """Inside the real range, or within 25 % of its nearest end (issue 32's realism line)."""
    return lo * 0.75 <= value <= hi * 1.25


def table(generated: list[dict[str, float]], real: dict[str, dict[str, float]]) -> str:
    head = f"{'statistic':44} {'real':>7} {'real range':>15} {'generated':>9} {'p10-p90 rooms':>17}"
    head += "".join(f" {name[:12]:>12}" for name in real)
    rows = [f"{len(generated)} generated rooms", "", head]
    for key, (pooled, lo, hi) in REAL.items():
        values = np.array([g[key] for g in generated if key in g])
        if not len(values):
            continue
        p10, p50, p90 = np.percentile(values, [10, 50, 90])
        row = f"{key:44} {pooled:7.3f} {lo:7.3f}-{hi:7.3f} {p50:9.3f} {p10:8.3f}-{p90:8.3f}"
        row += "".join(f" {r.get(key, float('nan')):12.3f}" for r in real.values())
        if key in STRUCTURE:
            row += "  in range" if within(p50, lo, hi) else "  OUT of range"
        rows.append(row)
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=12)
    parser.add_argument("--seed", type=int, default=777)
    parser.add_argument("--data", type=Path, help="measure an existing corpus instead of generating one")
    parser.add_argument("--real", type=Path, nargs="*", default=[], help="real scene folders to measure too")
    args = parser.parse_args()
    real = {}
    for folder in args.real:
        mesh, labels = next((m, lab) for m, lab in scene_files(folder.parent) if m.parent == folder)
        real[folder.name] = measure(mesh, read_mesh(labels).labels)
    with tempfile.TemporaryDirectory() as tmp:
        root = args.data
        if root is None:
            root = Path(tmp)
            cmd = [
                sys.executable,
                "-m",
                "jpseg",
                "synth",
                tmp,
                "--scenes",
                str(args.scenes),
                "--seed",
                str(args.seed),
                "-q",
            ]
            subprocess.run(cmd, check=True)
        files = scene_files(root)
        if not files:
            sys.exit(f"no scenes with a labels PLY in {root}")
        generated = [measure(m, read_mesh(lab).labels, i) for i, (m, lab) in enumerate(files)]
    print(table(generated, real))


if __name__ == "__main__":
    main()
