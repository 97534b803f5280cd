"""How well predict's confidence tells right labels from wrong ones: the AUROC of the per-vertex
confidence (the mean probability of the label given) with the vertices labelled right as
positives, over the vertices whose ground truth is one of the 20 benchmark classes.

    python experiments/confidence.py OUT SCENE... [--json]
    python experiments/confidence.py OUT --data-root DATA --split test [--json]

OUT is predict's output root (``OUT/predictions/<scene>_labels.ply``, which carries the
``confidence`` vertex property); scenes are ScanNet scene folders with ground truth, read as
``jpseg eval`` reads them. Prints each scene's AUROC, vertex accuracy and mean confidence, then
the pooled AUROC over every scene's vertices.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from jpseg.classes import is_valid_id
from jpseg.evaluate import auroc
from jpseg.io.layout import predictions_dir
from jpseg.io.mesh import read_mesh
from jpseg.io.scannet import scene_from_path, split_scenes


def measure(out: Path, scenes) -> dict:
    """Per scene and pooled: AUROC of the confidence (right vs wrong), accuracy, mean confidence."""
    rows, pooled_conf, pooled_right = {}, [], []
    for scene in scenes:
        labelled = read_mesh(predictions_dir(out) / f"{scene.id}_labels.ply")
        gt = scene.ground_truth()
        scored = is_valid_id(gt)
        right = (labelled.labels == gt)[scored]
        conf = labelled.confidence[scored]
        rows[scene.id] = {
            "auroc": auroc(conf, right),
            "accuracy": float(right.mean()),
            "mean_confidence": float(conf.mean()),
        }
        pooled_conf.append(conf)
        pooled_right.append(right)
    conf, right = np.concatenate(pooled_conf), np.concatenate(pooled_right)
    return {"scenes": rows, "pooled": {"auroc": auroc(conf, right), "accuracy": float(right.mean())}}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("out", type=Path)
    parser.add_argument("scenes", type=Path, nargs="*")
    parser.add_argument("--data-root", type=Path)
    parser.add_argument("--split")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    scenes = [scene_from_path(p) for p in args.scenes]
    if args.split:
        scenes += split_scenes(args.split, args.data_root)
    result = measure(args.out, scenes)
    if args.json:
        print(json.dumps(result, indent=1))
        return
    for sid, row in result["scenes"].items():
        auc, acc, conf = row["auroc"], row["accuracy"], row["mean_confidence"]
        print(f"{sid}: AUROC {auc:.3f}, accuracy {acc:.3f}, confidence {conf:.3f}")
    print(f"pooled over {len(result['scenes'])} scenes: AUROC {result['pooled']['auroc']:.3f}")


if __name__ == "__main__":
    main()
