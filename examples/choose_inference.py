"""The recipe's choice of predict's defaults for the shipped weights, made on the generated
validation rooms only (``examples/train_demo.sh``, between steps 2 and 3).

    python examples/choose_inference.py WORK_DIR [--shares 0,0.25,0.5,0.75,1]
    python examples/choose_inference.py WORK_DIR --chosen   # prints the chosen SHARE VOTE of choice.json

Reads the validation rooms' class probabilities of the joint network alone (``WORK/points/val-joint``)
and of the geometry-only network (``WORK/points/val-geometry``), both predicted with ``--save-scores``
and the vertex vote; blends them at each share (``1 - share`` of the joint network's plus ``share``
of the geometry-only one's, as ``predict --geometry-share`` does: share 1 is the geometry-only
network, 0 the joint one) and labels every vertex with either vote. Writes ``WORK/choice.json``
(every pair's pooled val mIoU and vertex accuracy, and the chosen pair: the highest mIoU, the
smaller share and then the vertex vote on a tie) and prints the chosen ``SHARE VOTE``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from jpseg.classes import index_to_nyu40  # noqa: E402
from jpseg.evaluate import SIZE, confusion_matrix, summarize  # noqa: E402
from jpseg.geometry import surface_normals  # noqa: E402
from jpseg.io.layout import PredictionFiles, predictions_dir  # noqa: E402
from jpseg.io.scannet import split_scenes  # noqa: E402
from jpseg.points.window import fill_uncovered  # noqa: E402
from jpseg.segments import over_segmentation, vote  # noqa: E402

VOTES = ("vertex", "segments")


def scores(root: Path, scene_id: str) -> np.ndarray:
    """A scene's saved class probabilities (N, 20) float32, from a predict run with --save-scores."""
    path = PredictionFiles.of(predictions_dir(root), scene_id).scores
    if not path.is_file():
        raise SystemExit(f"{path}: no saved scores (predict the val split with --save-scores)")
    return np.load(path).astype(np.float32)


def blend(joint: np.ndarray, shape: np.ndarray, share: float) -> np.ndarray:
    """``1 - share`` of ``joint`` plus ``share`` of ``shape`` where both cover a vertex, else the one
    that does (predict's blend; a row of zeros is a vertex its network's windows did not cover)."""
    mine, theirs = joint.sum(axis=1) > 0, shape.sum(axis=1) > 0
    w_mine = np.where(theirs, 1.0 - share, 1.0) * mine
    w_theirs = np.where(mine, share, 1.0) * theirs
    return (joint * w_mine[:, None] + shape * w_theirs[:, None]).astype(np.float32)


def choose(work: Path, shares: list[float]) -> dict:
    """Every (share, vote)'s pooled val scores and the chosen pair."""
    pts = work / "points"
    confusions = {(s, v): np.zeros((SIZE, SIZE), np.uint64) for s in shares for v in VOTES}
    scenes = split_scenes("val", pts / "data")
    for scene in scenes:
        mesh = scene.read_mesh()
        gt = scene.ground_truth()
        joint, shape = scores(pts / "val-joint", scene.id), scores(pts / "val-geometry", scene.id)
        if not (len(gt) == len(joint) == len(shape) == mesh.num_vertices):
            raise SystemExit(f"{scene.id}: ground truth, scores and mesh disagree on the vertex count")
        patches = over_segmentation(mesh.vertices, mesh.faces, surface_normals(mesh))
        for share in shares:
            probs = blend(joint, shape, share)
            index = fill_uncovered(mesh.vertices, probs.argmax(axis=1), probs.sum(axis=1) > 0)
            for name in VOTES:
                chosen = vote(probs, patches, index) if name == "segments" else index
                confusions[share, name] += confusion_matrix(gt, index_to_nyu40(chosen))
    rows = []
    for (share, name), confusion in confusions.items():
        summary = summarize(confusion)
        rows.append({"share": share, "vote": name, "miou": summary["miou"], "accuracy": summary["accuracy"]})
    best = max(rows, key=lambda r: (round(r["miou"], 6), -r["share"], r["vote"] == "vertex"))
    return {
        "rule": "highest pooled val mIoU; on a tie the smaller share, then the vertex vote",
        "val_scenes": [s.id for s in scenes],
        "rows": rows,
        "chosen": {"share": best["share"], "vote": best["vote"]},
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("work", type=Path)
    parser.add_argument("--shares", default="0,0.25,0.5,0.75,1", help="geometry shares to try")
    parser.add_argument("--chosen", action="store_true", help="print the pair WORK/choice.json chose")
    args = parser.parse_args(argv)
    out = args.work / "choice.json"
    if args.chosen:
        if not out.is_file():
            raise SystemExit(f"{out}: no choice made yet (run without --chosen first)")
        print(chosen_words(json.loads(out.read_text())))
        return 0
    shares = [float(s) for s in args.shares.split(",")]
    result = choose(args.work, shares)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(result, indent=1) + "\n")
    tmp.replace(out)
    for r in result["rows"]:
        print(
            f"share {r['share']:g}, {r['vote']} vote: val mIoU {100 * r['miou']:.1f} %, "
            f"accuracy {100 * r['accuracy']:.1f} %",
            file=sys.stderr,
        )
    print(chosen_words(result))
    return 0


def chosen_words(result: dict) -> str:
    """``SHARE VOTE`` of a choice, as the recipe reads them (``0.25 segments``; ``0`` for no blend)."""
    return f"{result['chosen']['share']:g} {result['chosen']['vote']}"


if __name__ == "__main__":
    sys.exit(main())
