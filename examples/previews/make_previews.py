"""Regenerate the README's previews: four generated rooms, each in its own colours beside its labels.

    python examples/previews/make_previews.py [--seed 0]

Generates the first ten rooms of ``jpseg synth --seed SEED`` in a temporary folder, draws the
bird's-eye previews of a kitchen, a bedroom, a living room and an office with ``jpseg colorize
--preview`` (mesh colours, and the ground-truth ``_vh_clean_2.labels.ply``), crops both to the
room and writes them side by side, 400 px high, in 256 colours, as ``<scene id>.png`` next to this script.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

HERE = Path(__file__).parent
ROOMS = ("scene1000_00", "scene1005_00", "scene1007_00", "scene1009_00")
HEIGHT = 400


def jpseg(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "jpseg", *args, "-q"], check=True)


def side_by_side(colours: Path, labels: Path) -> np.ndarray:
    a, b = cv2.imread(str(colours)), cv2.imread(str(labels))
    h = max(len(a), len(b))  # (a labels preview with a long legend is the taller)
    a, b = (np.pad(img, ((0, h - len(img)), (0, 0), (0, 0)), constant_values=255) for img in (a, b))
    ink = np.argwhere((np.minimum(a, b) < 250).any(axis=2))
    (y0, x0), (y1, x1) = ink.min(axis=0), ink.max(axis=0) + 1
    crops = [img[y0:y1, x0:x1] for img in (a, b)]
    scale = HEIGHT / (y1 - y0)
    crops = [cv2.resize(c, (round((x1 - x0) * scale), HEIGHT), interpolation=cv2.INTER_AREA) for c in crops]
    return np.concatenate([crops[0], np.full((HEIGHT, 16, 3), 255, np.uint8), crops[1]], axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        jpseg("synth", str(root / "data"), "--scenes", "10", "--seed", str(args.seed))
        for sid in ROOMS:
            folder = root / "data" / "scans" / sid
            jpseg("colorize", str(folder / f"{sid}_vh_clean_2.ply"), "--preview", str(root / "colours.png"))
            jpseg(
                "colorize",
                str(folder / f"{sid}_vh_clean_2.labels.ply"),
                "--preview",
                str(root / "labels.png"),
            )
            out = HERE / f"{sid}.png"
            rgb = side_by_side(root / "colours.png", root / "labels.png")[..., ::-1]
            Image.fromarray(np.ascontiguousarray(rgb)).quantize(256).save(out, optimize=True)
            print(f"wrote {out}")


if __name__ == "__main__":
    main()
