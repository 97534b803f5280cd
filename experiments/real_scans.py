"""How jpseg labels real scans: the joint network, the 2D network alone and a geometry-only point
network on a folder of ScanNet scenes with ground truth, each run as a user runs it.

    python experiments/real_scans.py DATA [--work WORK] [--into DIR] [--gt GT_DIR]
        [--weights P] [--image-weights I] [--geometry-weights G] [--geometry-share S]
        [--vote vertex|segments] [--rotations N]

DATA holds ScanNet scene folders (directly, or under ``scans/``), each with its ground truth as
``segs.json`` + ``aggregation.json`` or ``_vh_clean_2.labels.ply``, or ``--gt`` names a folder of
``<scene>.txt`` ground-truth files. For every scene it runs

- the joint network: ``jpseg predict SCENE --out WORK/joint`` (the default command: synthetic
  views, the image network the point weights record, then the point network, with the geometry-only
  network blended in when the weights record it or ``--geometry-share`` asks for it);
- the joint network alone: the same with ``--geometry-share 0``, into ``WORK/joint-alone``;
- the 2D network alone: ``jpseg backproject SCENE --out WORK/joint --labels`` on the same views
  and with the same ``--adapt-bn`` as the joint row's features (each vertex takes the argmax of its
  averaged 2D probabilities, an unseen vertex its nearest seen neighbour's);
- a geometry-only point network (xyz, normals and the scene encoder; no image features):
  ``jpseg predict SCENE --out WORK/geometry --weights G``, by default the bundled
  ``points_geometry.safetensors``;

then scores the three folders with ``jpseg eval``'s counting (pooled over the scenes, and per
scene) and writes into DIR (default ``WORK/report``): ``report.md`` (mIoU, vertex accuracy and
per-class IoU of the four rows), ``report.json`` (every number, the costliest confusions) and one
``<scene>.png`` per scene: its colours, its ground truth and the four predictions, rendered from
the same viewpoint, with a legend of the classes shown and their share of the ground truth.
Every step reuses finished work whose stamps match (``--continue``), so a rerun only scores.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from jpseg.classes import palette_colors  # noqa: E402
from jpseg.evaluate import GroundTruth, confusion_matrix, confusion_pairs, evaluate, summarize  # noqa: E402
from jpseg.io.benchmark import read_labels, write_labels  # noqa: E402
from jpseg.io.scannet import SceneRef, scene_from_path  # noqa: E402
from jpseg.render.preview import legend_strip, render_preview  # noqa: E402
from jpseg.weights import BUNDLED_GEOMETRY, bundled_weights  # noqa: E402

#: report row -> (output root under WORK, predictions folder in it)
ROWS = {
    "joint": ("joint", "predictions"),
    "joint alone": ("joint-alone", "predictions"),
    "2D only": ("joint", "predictions-2d"),
    "geometry only": ("geometry", "predictions"),
}
PANEL = (640, 480)


def scenes_of(data: Path) -> list[SceneRef]:
    """The scene folders of a data root (directly in it or under ``scans/``), or DATA itself when
    it is one scene folder."""
    if any(p.suffix == ".ply" for p in data.glob("*_vh_clean_2.ply")):
        return [scene_from_path(data)]
    folders = sorted(
        p
        for sub in (data, data / "scans")
        if sub.is_dir()
        for p in sub.iterdir()
        if p.is_dir() and (p / f"{p.name}_vh_clean_2.ply").is_file()
    )
    if not folders:
        raise SystemExit(
            f"error: {data}: no ScanNet scene folders (<id>/<id>_vh_clean_2.ply) in it or in scans/"
        )
    return [scene_from_path(p) for p in folders]


def jpseg(*args: str | Path) -> None:
    """Run one jpseg command as a user would; stop on failure."""
    cmd = [sys.executable, "-m", "jpseg", *map(str, args)]
    print("$ jpseg " + " ".join(map(str, args)), flush=True)
    if subprocess.run(cmd, env=os.environ).returncode != 0:
        raise SystemExit(f"error: jpseg {args[0]} failed")


def ground_truth(scenes: list[SceneRef], gt_dir: Path | None, work: Path) -> Path:
    """A folder of ``<scene>.txt`` ground truth: ``gt_dir`` as given, else written from the scenes."""
    if gt_dir is not None:
        return gt_dir
    folder = work / "gt"
    folder.mkdir(parents=True, exist_ok=True)
    for s in scenes:
        path = folder / f"{s.id}.txt"
        if not path.is_file():
            write_labels(path, s.ground_truth())
    return folder


def run_rows(scenes: list[SceneRef], work: Path, args: argparse.Namespace) -> None:
    paths = [s.folder or s.mesh_path for s in scenes]
    weights = ["--weights", args.weights] if args.weights else []
    image = ["--image-weights", args.image_weights] if args.image_weights else []
    vote = ["--vote", args.vote] if args.vote else []
    turns = ["--rotations", args.rotations] if args.rotations else []
    blend = []
    if args.geometry_share is not None:
        blend = ["--geometry-share", args.geometry_share]
        if args.geometry_share > 0:
            blend += ["--geometry-weights", args.geometry_weights]
    common = ["--continue", "--quiet", *weights, *image, *vote, *turns]
    jpseg("predict", *paths, "--out", work / "joint", *common, *blend)
    jpseg("predict", *paths, "--out", work / "joint-alone", *common, "--geometry-share", "0")
    recorded = json.loads((work / "joint" / "predictions" / f"{scenes[0].id}.json").read_text())
    made = json.loads(
        (work / "joint" / scenes[0].id / "features" / recorded["source"] / "stamp.json").read_text()
    )
    adapt = ["--adapt-bn"] if made["settings"].get("adapt_bn") else []  # the features the joint row used
    jpseg(
        "backproject",
        *paths,
        "--out",
        work / "joint",
        "--labels",
        "--quiet",
        "--weights",
        recorded["image_weights"],
        "--source",
        recorded["source"],
        *adapt,
    )
    jpseg(
        "predict",
        *paths,
        "--out",
        work / "geometry",
        "--continue",
        "--quiet",
        "--weights",
        args.geometry_weights,
        *vote,
    )


def score(pred: Path, gt: Path, scenes: list[SceneRef]) -> dict:
    """Pooled scores of a predictions folder and each scene's."""
    evaluation = evaluate([(s.id, pred / f"{s.id}.txt", GroundTruth(gt / f"{s.id}.txt")) for s in scenes])
    result = evaluation.to_json()
    result["confusion_pairs"] = confusion_pairs(evaluation.confusion, top=6, by_share=True)
    result["per_scene"] = {}
    for s in scenes:
        truth = read_labels(gt / f"{s.id}.txt")
        got = summarize(confusion_matrix(truth, read_labels(pred / f"{s.id}.txt", len(truth))))
        result["per_scene"][s.id] = {"miou": got["miou"], "accuracy": got["accuracy"]}
    return result


def panel(image: np.ndarray, title: str) -> np.ndarray:
    out = cv2.resize(image, PANEL, interpolation=cv2.INTER_AREA)
    cv2.putText(out, title, (12, 30), cv2.FONT_HERSHEY_SIMPLEX, 0.8, (0, 0, 0), 2, cv2.LINE_AA)
    return out


def figure(scene: SceneRef, gt: Path, work: Path, into: Path) -> Path:
    """``<scene>.png``: colour, ground truth and the rows' labels from one viewpoint, and a legend."""
    mesh = scene.read_mesh()
    truth = read_labels(gt / f"{scene.id}.txt", mesh.num_vertices)
    shown = [("colour", mesh.colors), ("ground truth", palette_colors(truth))]
    labels = [truth]
    for name, (root, folder) in ROWS.items():
        pred = read_labels(work / root / folder / f"{scene.id}.txt", mesh.num_vertices)
        labels.append(pred)
        shown.append((name, palette_colors(pred)))
    images = [panel(render_preview(mesh.vertices, mesh.faces, c, 960, 720)[..., ::-1], t) for t, c in shown]
    images += [np.full_like(images[0], 255)] * (-len(images) % 3)  # (rows of three panels)
    grid = np.concatenate([np.concatenate(images[i : i + 3], 1) for i in range(0, len(images), 3)], 0)
    key = legend_strip(truth, grid.shape[1], shown=np.concatenate(labels))[..., ::-1]  # RGB -> BGR
    path = into / f"{scene.id}.png"
    cv2.imwrite(str(path), np.concatenate([grid, key], 0))
    return path


def blend_note(blend: dict | None) -> str:
    """What the joint row blends in, for the report's first line."""
    if not blend:
        return ""
    return f", {100 * blend['share']:g} % of `{blend['weights']}`'s probabilities blended in"


def inference_note(inference: dict) -> str:
    """`` (segments vote, 4 rotations)``: how the joint rows voted and turned, for the first line."""
    turns = inference["rotations"]
    return f" ({inference['vote']} vote, {turns} rotation{'s' * (turns != 1)})"


def markdown(report: dict) -> str:
    rows = report["rows"]
    names = list(rows)
    lines = ["| class | " + " | ".join(names) + " |", "|---|" + "---:|" * len(names)]
    ious = {n: {c["name"]: c["iou"] for c in r["classes"]} for n, r in rows.items()}
    for cls in ious[names[0]]:
        if all(ious[n][cls] is None for n in names):
            continue
        cells = ["–" if ious[n][cls] is None else f"{100 * ious[n][cls]:.1f}" for n in names]
        lines.append(f"| {cls} | " + " | ".join(cells) + " |")
    lines.append("| **mIoU** | " + " | ".join(f"**{100 * rows[n]['mean_iou']:.1f}**" for n in names) + " |")
    lines.append(
        "| vertex accuracy | " + " | ".join(f"{100 * rows[n]['accuracy']:.1f}" for n in names) + " |"
    )
    scenes = [
        "| scene | " + " | ".join(f"{n} mIoU / acc." for n in names) + " |",
        "|---|" + "---:|" * len(names),
    ]
    for sid in rows[names[0]]["per_scene"]:
        got = [rows[n]["per_scene"][sid] for n in names]
        cells = [f"{100 * g['miou']:.1f} / {100 * g['accuracy']:.1f}" for g in got]
        scenes.append(f"| {sid} | " + " | ".join(cells) + " |")
    pairs = ["| ground truth | predicted as | share of the class |", "|---|---|---:|"]
    pairs += [
        f"| {p['truth']} | {p['predicted']} | {100 * p['share_of_truth']:.1f} % |"
        for p in rows["joint"]["confusion_pairs"]
    ]
    return "\n".join(
        [
            f"# Real scans: {len(report['scenes'])} scene(s)",
            "",
            f"Weights: joint `{report['weights']['points']}` with image network "
            f"`{report['weights']['image']}`{blend_note(report['weights'].get('joint_blend'))}"
            f"{inference_note(report['joint_inference'])}; "
            f"geometry only `{report['weights']['geometry']}`. IoU % pooled "
            "over the scenes, counted as `jpseg eval` (and ScanNet's evaluator) count: a class with neither "
            "ground truth nor prediction is left out, one predicted but absent counts 0.",
            "",
            *lines,
            "",
            "## Per scene",
            "",
            *scenes,
            "",
            "## The joint network's costliest confusions",
            "",
            *pairs,
            "",
            *[f"![{sid}]({sid}.png)" for sid in report["scenes"]],
            "",
        ]
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("data", type=Path, help="a folder of ScanNet scene folders (or one scene folder)")
    parser.add_argument(
        "--work", type=Path, default=Path("real-scans"), help="output root of the runs [./real-scans]"
    )
    parser.add_argument("--into", type=Path, help="where the report goes [WORK/report]")
    parser.add_argument("--gt", type=Path, help="a folder of <scene>.txt ground truth [from the scenes]")
    parser.add_argument("--weights", type=Path, help="joint point weights [bundled]")
    parser.add_argument("--image-weights", type=Path, help="image weights [what the point weights record]")
    parser.add_argument(
        "--geometry-share",
        type=float,
        help="share of the geometry-only network (--geometry-weights) blended into the joint row's "
        "probabilities [what the joint weights record]",
    )
    parser.add_argument(
        "--vote",
        choices=("vertex", "segments"),
        help="predict's --vote for both point rows [what the weights record]",
    )
    parser.add_argument(
        "--rotations",
        type=int,
        help="predict's --rotations for the joint rows [what the joint weights record]",
    )
    parser.add_argument(
        "--geometry-weights",
        type=Path,
        default=None,
        help=f"geometry-only point weights: the geometry row, and the joint row's blend with "
        f"--geometry-share [bundled {BUNDLED_GEOMETRY}]",
    )
    args = parser.parse_args(argv)
    args.geometry_weights = args.geometry_weights or bundled_weights(BUNDLED_GEOMETRY)
    scenes = scenes_of(args.data)
    work = args.work
    into = args.into or work / "report"
    into.mkdir(parents=True, exist_ok=True)
    run_rows(scenes, work, args)
    gt = ground_truth(scenes, args.gt, work)
    joint_json = json.loads((work / "joint" / "predictions" / f"{scenes[0].id}.json").read_text())
    report = {
        "scenes": [s.id for s in scenes],
        "weights": {
            "points": joint_json["weights"],
            "image": joint_json["image_weights"],
            "geometry": str(args.geometry_weights),
            "joint_blend": joint_json.get("geometry_blend"),
        },
        "joint_inference": {"vote": joint_json["vote"], "rotations": joint_json["rotations"]},
        "rows": {name: score(work / root / folder, gt, scenes) for name, (root, folder) in ROWS.items()},
    }
    for row in report["rows"].values():
        row.pop("confusion_matrix")
    (into / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    (into / "report.md").write_text(markdown(report))
    for s in scenes:
        figure(s, gt, work, into)
    for name, row in report["rows"].items():
        print(
            f"{name:>14}: mIoU {100 * row['mean_iou']:.1f} %, vertex accuracy {100 * row['accuracy']:.1f} %"
        )
    print(f"wrote {into / 'report.md'}, report.json and {len(scenes)} PNG(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
