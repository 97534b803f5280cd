"""How close generated rooms measure to real ScanNet scans: label statistics beside the real ones.

    python benchmarks/synth_realism.py [--scenes 40] [--seed 0] [--spacing S]
    python benchmarks/synth_realism.py --data DATA_ROOT

Generates ``--scenes`` rooms with ``jpseg synth`` into a temporary folder (or reads the scenes of
an existing corpus with ``--data``: folders holding ``<id>_vh_clean_2.labels.ply``, directly or
under ``scans/``) and prints, beside the real validation set's figures and the absolute gap:
the vertex share of every benchmark class and of everything outside the 20 classes (with
unannotated, otherprop and the other nyu40 classes apart), the share of rooms that hold each
class, objects (annotated instances) per room and vertices per room (median, p10, p90).

The real figures are parsed from ``shared/reference/scannet_val_statistics.md`` when that file is
there (``--reference``), else taken from the constants below (the same numbers).
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from jpseg.classes import CLASS_NAMES, VALID_CLASS_IDS
from jpseg.io.mesh import read_mesh

REFERENCE = Path("/work/shared/reference/scannet_val_statistics.md")
#: ScanNet v2 val (312 scenes): nyu40 id -> (share of all vertices %, scenes that hold it).
REAL_CLASSES = {
    1: (22.08, 305),
    2: (18.13, 312),
    3: (2.83, 139),
    4: (1.85, 61),
    5: (6.41, 220),
    6: (1.59, 69),
    7: (2.99, 178),
    8: (3.23, 219),
    9: (2.80, 166),
    10: (2.27, 46),
    11: (0.42, 90),
    12: (0.45, 47),
    14: (1.32, 84),
    16: (1.33, 48),
    24: (0.45, 46),
    28: (0.32, 27),
    33: (0.23, 51),
    34: (0.21, 80),
    36: (0.19, 31),
    39: (3.30, 240),
}
REAL_SCENES = 312
REAL_OUTSIDE = {
    "outside the 20 classes": 27.6,
    "  unannotated (0)": 12.1,
    "  otherprop (40)": 3.8,
    "  other nyu40 classes": 11.7,
}
REAL_VERTICES = {"median": 145_841, "p10": 60_533, "p90": 269_503}


def parse_reference(text: str) -> tuple[dict, dict, dict, int]:
    """Class shares, outside shares and vertex percentiles from the reference markdown."""
    classes = {
        int(m[1]): (float(m[2]), int(m[3]))
        for m in re.finditer(r"^\| [\w -]+ \| (\d+) \| ([\d.]+) % \| (\d+) \|$", text, re.M)
    }
    num = lambda pattern: float(re.search(pattern, text)[1].replace(",", ""))  # noqa: E731
    outside = {
        "outside the 20 classes": num(r"outside the 20 benchmark classes: ([\d.]+) %"),
        "  unannotated (0)": num(r"id 0: ([\d.]+) %"),
        "  otherprop (40)": num(r"id 40: ([\d.]+) %"),
        "  other nyu40 classes": num(r"bag: ([\d.]+) %"),
    }
    vertices = {
        "median": num(r"median ([\d,]+)"),
        "p10": num(r"10th percentile ([\d,]+)"),
        "p90": num(r"90th ([\d,]+)"),
    }
    scenes = int(num(r"all (\d+) validation scenes"))
    if len(classes) != len(VALID_CLASS_IDS):
        raise ValueError("reference table: expected 20 class rows")
    return classes, outside, vertices, scenes


def scene_folders(root: Path) -> list[Path]:
    return sorted(
        {p.parent for p in root.glob("*/*_vh_clean_2.labels.ply")}
        | {p.parent for p in root.glob("scans/*/*_vh_clean_2.labels.ply")}
    )


def measure(folders: list[Path]) -> dict:
    """Per-scene label counts (nyu40 ids 0..40), object counts and vertex counts."""
    counts, objects, vertices = [], [], []
    for folder in folders:
        labels = read_mesh(next(folder.glob("*_vh_clean_2.labels.ply"))).labels
        counts.append(np.bincount(np.clip(labels, 0, 40), minlength=41))
        agg = json.loads(next(folder.glob("*.aggregation.json")).read_text())
        objects.append(len(agg["segGroups"]))
        vertices.append(len(labels))
    return {"counts": np.array(counts), "objects": np.array(objects), "vertices": np.array(vertices)}


def report(stats: dict, classes: dict, outside: dict, real_vertices: dict, real_scenes: int) -> str:
    counts = stats["counts"]
    total = counts.sum()
    share = 100.0 * counts.sum(axis=0) / total
    held = 100.0 * (counts > 0).mean(axis=0)
    rows = [
        f"{len(counts)} generated rooms, {total:,} vertices",
        "",
        f"{'':28} {'real %':>8} {'synth %':>8} {'gap':>6}   {'real rooms %':>12} {'synth rooms %':>13} "
        f"{'gap':>6}",
    ]
    for cid, name in zip(VALID_CLASS_IDS, CLASS_NAMES, strict=True):
        r_share, r_scenes = classes[cid]
        r_held = 100.0 * r_scenes / real_scenes
        rows.append(
            f"{name:28} {r_share:8.2f} {share[cid]:8.2f} {abs(share[cid] - r_share):6.2f}   "
            f"{r_held:12.1f} {held[cid]:13.1f} {abs(held[cid] - r_held):6.1f}"
        )
    benchmark = np.zeros(41, bool)
    benchmark[list(VALID_CLASS_IDS)] = True
    other = ~benchmark
    other[[0, 40]] = False
    synth_outside = {
        "outside the 20 classes": share[~benchmark].sum(),
        "  unannotated (0)": share[0],
        "  otherprop (40)": share[40],
        "  other nyu40 classes": share[other].sum(),
    }
    rows.append("")
    for key, real in outside.items():
        rows.append(f"{key:28} {real:8.2f} {synth_outside[key]:8.2f} {abs(synth_outside[key] - real):6.2f}")
    rows.append("")
    rows.append(f"{'vertices per room':28} {'real':>8} {'synth':>8} {'gap %':>6}")
    v = stats["vertices"]
    for key, q in (("median", 50), ("p10", 10), ("p90", 90)):
        s = float(np.percentile(v, q))
        rows.append(
            f"  {key:26} {real_vertices[key]:8.0f} {s:8.0f} {100 * abs(s / real_vertices[key] - 1):6.1f}"
        )
    o = stats["objects"]
    rows.append(
        f"{'objects per room':28} median {np.median(o):.0f}, p10 {np.percentile(o, 10):.0f}, "
        f"p90 {np.percentile(o, 90):.0f} (real: not in the reference file)"
    )
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--scenes", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--spacing", type=float)
    parser.add_argument("--data", type=Path, help="measure an existing corpus instead of generating one")
    parser.add_argument("--reference", type=Path, default=REFERENCE)
    args = parser.parse_args()
    if args.reference.is_file():
        classes, outside, vertices, scenes = parse_reference(args.reference.read_text("utf-8"))
    else:
        classes, outside, vertices, scenes = REAL_CLASSES, REAL_OUTSIDE, REAL_VERTICES, REAL_SCENES
    if args.data is not None:
        stats = measure(scene_folders(args.data))
    else:
        with tempfile.TemporaryDirectory() as tmp:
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
            ] + ([] if args.spacing is None else ["--spacing", str(args.spacing)])
            subprocess.run(cmd, check=True)
            stats = measure(scene_folders(Path(tmp)))
    if not len(stats["vertices"]):
        sys.exit("no scenes with a labels PLY found")
    print(report(stats, classes, outside, vertices, scenes))


if __name__ == "__main__":
    main()
