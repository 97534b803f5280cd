"""The test report of the demo-weights recipe (``examples/train_demo.sh``, step 3).

    python examples/demo_report.py WORK_DIR [--into DIR] [--vote VOTE] [--geometry-share S]
        [--rotations N] --joint-run RUN [--real JSON] [--candidate NAME=RUN] [--trainings-from JSON]

Scores the recipe's four predictions of the held-out test rooms with ``jpseg eval`` (what predict
gives with the shipped weights: the joint network with the geometry-only one blended in; the joint
network alone; the 2D network alone from ``backproject --labels``; the geometry-only network),
and writes into DIR: ``report.json`` (every score, the costliest confusion pairs, training times),
``report.md`` (the tables, beside the paper's ScanNet val numbers) and ``curves.png`` (val mIoU
against training time for every training of the recipe; needs matplotlib, the ``experiments`` extra);
and into ``WORK_DIR/ship/`` the three files to bundle: the image network as trained, and the joint
network (``--joint-run``: the run folder under WORK_DIR whose ``best.safetensors`` the test
predictions were made with) and the geometry-only network with these test scores added to their
metadata (``training.test``; tensors unchanged) and, with ``--vote``, the vote ``predict`` is to use
with them (``training.inference.vote``; the test predictions must have been made with it) and, with
``--geometry-share``, the blend of the geometry-only network into the joint one's probabilities
(``training.inference.geometry``: the shipped geometry file and the share) and, with
``--rotations``, the turns of the scene predict labels it in (``training.inference.rotations``).
``--real`` adds the real-scan report's rows (``experiments/real_scans.py``'s ``report.json``) to
the report, and ``WORK_DIR/choice.json`` (``examples/choose_inference.py``) the val rooms' table
of the blend and vote that predict's defaults were chosen by.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(REPO / "experiments"), str(REPO)]

from tables import PAPER_CLASSES, TABLE1, TABLE3  # noqa: E402

from jpseg import api  # noqa: E402
from jpseg.evaluate import confusion_pairs  # noqa: E402

#: report column -> (predictions folder under WORK, the paper's row: Table 1's, or Table 3's xyz + n + gc)
ROWS = {
    "joint": ("points/out/predictions", "ours-syn"),
    "joint alone": ("points/out-joint/predictions", None),
    "2D only": ("points/out/predictions-2d", "deeplab"),
    "geometry only": ("points/out-geometry/predictions", "xyz+n+gc"),
}
RUNS = {
    "image network": "image/run",
    "joint (lite, all inputs)": "points/run",
    "joint, 3000 more steps": "points/run-more",
    "joint, 4000 more steps": "points/run-more-2",
    "joint, 4000 more steps again": "points/run-more-3",
    "joint, 4000 more steps from the mean of rounds 2-3": "points/run-more-4",
    "geometry only (lite, xyz + n + gc)": "points/run-geometry",
}


def score(work: Path, folder: str) -> dict:
    evaluation = api.evaluate(pred=work / folder, split="test", data_root=work / "points" / "data")
    result = evaluation.to_json()
    result["vertex_accuracy"] = result.pop("accuracy")
    return result


def check_joint(work: Path, joint_run: str) -> None:
    """The joint test predictions must have been made with ``joint_run``'s best network (what is
    shipped with their scores): every prediction's stamp names that file's hash."""
    from jpseg.io.stamp import sha256

    weights = work / joint_run / "best.safetensors"
    expected = sha256(weights)
    for summary in sorted((work / ROWS["joint"][0]).glob("*.json")):
        made = json.loads(summary.read_text())["stamp"]["weights"]["points"]
        if made["sha256"] != expected:
            raise SystemExit(f"{summary}: predicted with other joint weights ({made['name']}) than {weights}")


def curve(run: Path) -> list[tuple[float, float]]:
    """(elapsed seconds, val mIoU) of every validation in the run's log."""
    with open(run / "log.csv", newline="") as fh:
        return [
            (float(r["elapsed_s"]), float(r["val_miou"])) for r in csv.DictReader(fh) if r.get("val_miou")
        ]


def summary(run: Path) -> dict:
    return json.loads((run / "summary.json").read_text())


def training(run: Path) -> dict:
    """A training's row of the report: its minutes, steps and best val mIoU."""
    points = curve(run)
    return {
        "minutes": (points[-1][0] if points else 0) / 60,
        "steps": summary(run).get("steps"),
        "best_val_miou": max((m for _, m in points), default=float("nan")),
    }


def plot(work: Path, runs: dict[str, str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, run in runs.items():
        points = curve(work / run)
        if points:
            ax.plot([t / 60 for t, _ in points], [100 * m for _, m in points], marker="o", label=name)
    ax.set_xlabel("training time (min, this 2-core CPU)")
    ax.set_ylabel("val mIoU (%)")
    ax.set_title("demo weights: val mIoU against training time (2D: pixels, 3D: vertices)")
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)


def choice_table(choice: dict) -> list[str]:
    """The report's section on predict's defaults: examples/choose_inference.py's table of the val
    rooms' scores by blend share and vote, and the pair chosen."""
    pick = choice["chosen"]
    lines = [
        "## predict's defaults, chosen on the val rooms",
        "",
        f"Pooled over the {len(choice['val_scenes'])} val rooms, mIoU / vertex accuracy %, by the "
        "geometry-only network's share of the blend (0: the joint network alone, 1: the "
        f"geometry-only one) and the vote; chosen: share {pick['share']:g}, {pick['vote']} vote "
        f"({choice['rule']}).",
        "",
        "| share | vertex vote | segments vote |",
        "|---:|---:|---:|",
    ]
    cells = {(r["share"], r["vote"]): r for r in choice["rows"]}
    for share in sorted({r["share"] for r in choice["rows"]}):
        pair = [cells.get((share, v)) for v in ("vertex", "segments")]
        scores = ["–" if r is None else f"{100 * r['miou']:.1f} / {100 * r['accuracy']:.1f}" for r in pair]
        lines.append(f"| {share:g} | " + " | ".join(scores) + " |")
    return [*lines, ""]


def markdown(report: dict) -> str:
    rows = report["rows"]
    table = {r.key: r for r in (*TABLE1, *TABLE3)}
    paper = [table[k] for _, k in ROWS.values() if k]  # (the paper's rows beside ours)
    head = [
        "class",
        *[f"{name} (test)" for name in rows],
        *[f"paper {p.name}" for p in paper],
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    ious = {name: {c["name"]: c["iou"] for c in r["classes"]} for name, r in rows.items()}
    for i, cls in enumerate(PAPER_CLASSES):
        ours = [f"{100 * ious[n][cls]:.1f}" if ious[n][cls] is not None else "absent" for n in rows]
        theirs = [f"{p.paper_classes[i]:.1f}" for p in paper]
        lines.append(f"| {cls} | " + " | ".join(ours + theirs) + " |")
    miou = [f"**{100 * r['mean_iou']:.1f}**" for r in rows.values()]
    lines.append("| **mIoU** | " + " | ".join(miou + [f"**{p.paper:.1f}**" for p in paper]) + " |")
    acc = [f"{100 * r['vertex_accuracy']:.1f}" for r in rows.values()]
    lines.append("| vertex accuracy | " + " | ".join(acc + [""] * len(paper)) + " |")
    pairs = ["| ground truth | predicted as | vertices | share of the class |", "|---|---|---|---|"]
    pairs += [
        f"| {p['truth']} | {p['predicted']} | {p['vertices']:,} | {100 * (p['share_of_truth'] or 0):.1f} % |"
        for p in report["confusion_pairs"]
    ]
    real = []
    if "real" in report:
        names = list(report["real"]["rows"])
        real = [
            "## Real scans",
            "",
            f"The same weights on real ScanNet scans ({', '.join(report['real']['scenes'])}; "
            "`experiments/real_scans.py`): IoU % pooled over the scenes.",
            "",
            "| class | " + " | ".join(names) + " |",
            "|---|" + "---:|" * len(names),
        ]
        rows_real = report["real"]["rows"]
        ious_real = {n: {c["name"]: c["iou"] for c in r["classes"]} for n, r in rows_real.items()}
        for cls in PAPER_CLASSES:
            cells = [ious_real[n].get(cls) for n in names]
            if all(c is None for c in cells):
                continue
            real.append(
                f"| {cls} | " + " | ".join("–" if c is None else f"{100 * c:.1f}" for c in cells) + " |"
            )
        real.append(
            "| **mIoU** | " + " | ".join(f"**{100 * rows_real[n]['mean_iou']:.1f}**" for n in names) + " |"
        )
        real.append(
            "| vertex accuracy | " + " | ".join(f"{100 * rows_real[n]['accuracy']:.1f}" for n in names) + " |"
        )
        real.append("")
    chosen = choice_table(report["choice"]) if "choice" in report else []
    runs = ["| training | time (min) | steps | best val mIoU |", "|---|---|---|---|"]
    for name, r in report["trainings"].items():
        runs.append(f"| {name} | {r['minutes']:.1f} | {r['steps']} | {100 * r['best_val_miou']:.1f} |")
    return "\n".join(
        [
            f"# Demo weights: held-out test rooms ({report['test_rooms']} generated "
            f"v{report['generator_version']} rooms)",
            "",
            "IoU (%) per class on the test rooms, beside the paper's ScanNet val numbers (Table 1); "
            f"point rows predicted with `--vote {report['vote']}`, the joint rows with `--rotations "
            f"{report['rotations']}`; joint: the joint network (`{report['joint_run']}`) with "
            f"{100 * report.get('geometry_share', 0):g} % of the geometry-only network's probabilities "
            "blended in (what `jpseg predict` gives with the shipped weights).",
            "",
            *lines,
            "",
            *real,
            *chosen,
            "## The confusions that cost the joint network most",
            "",
            *pairs,
            "",
            "## Trainings",
            "",
            *runs,
            "",
            "![val mIoU against training time](curves.png)",
            "",
            *(
                [f"The curves are from an earlier run of this report; {report['curves_note']}", ""]
                if report.get("curves_note")
                else []
            ),
        ]
    )


def ship(work: Path, report: dict, vote: str | None, share: float | None, rotations: int | None) -> Path:
    """``WORK/ship/``: the image weights as trained, the point weights with ``training.test`` (and
    ``training.inference``: ``vote`` when given, and for the joint weights the geometry blend and
    the rotations when ``share`` and ``rotations`` are)."""
    from jpseg.weights import load_weights, save_weights

    folder = work / "ship"
    folder.mkdir(exist_ok=True)
    shutil.copyfile(work / "image/run/best.safetensors", folder / "image_demo.safetensors")
    rows = report["rows"]
    test = {
        "scenes": rows["joint"]["scene_ids"],
        "generator_version": report["generator_version"],
        **{
            key: {
                "miou": rows[name]["mean_iou"],
                "vertex_accuracy": rows[name]["vertex_accuracy"],
                "class_iou": {c["name"]: c["iou"] for c in rows[name]["classes"]},
            }
            for key, name in (
                ("joint", "joint"),
                ("joint_alone", "joint alone"),
                ("image_only", "2D only"),
                ("geometry_only", "geometry only"),
            )
        },
    }
    shipped = {
        "points_demo.safetensors": report["joint_run"],
        "points_geometry.safetensors": "points/run-geometry",
    }
    for name, run in shipped.items():
        state, meta = load_weights(work / run / "best.safetensors", "points")
        training = {**meta["training"], "test": test}
        inference = {"vote": vote} if vote is not None else {}
        if share and name == "points_demo.safetensors":  # (share 0: no blend to record)
            inference["geometry"] = {"weights": "points_geometry.safetensors", "share": share}
        if rotations and name == "points_demo.safetensors":
            inference["rotations"] = rotations
        if inference:
            training["inference"] = inference
        save_weights(folder / name, state, "points", meta["config"], training)
    return folder


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("work", type=Path)
    parser.add_argument("--into", type=Path, help="output folder [WORK/test]")
    parser.add_argument(
        "--candidate",
        action="append",
        default=[],
        metavar="NAME=RUN",
        help="another training (run folder under WORK) for the curves and the trainings table",
    )
    parser.add_argument(
        "--vote",
        choices=("vertex", "segments"),
        help="the vote the test predictions were made with, recorded in the shipped point weights",
    )
    parser.add_argument(
        "--geometry-share",
        type=float,
        help="the geometry blend the test predictions were made with, recorded in the shipped joint weights",
    )
    parser.add_argument(
        "--rotations",
        type=int,
        help="the joint test predictions' --rotations, recorded in the shipped joint weights",
    )
    parser.add_argument(
        "--joint-run",
        required=True,
        help="the run folder under WORK whose best.safetensors the joint test predictions were made "
        "with: the joint network shipped",
    )
    parser.add_argument("--real", type=Path, help="report.json of experiments/real_scans.py to add")
    parser.add_argument(
        "--trainings-from",
        type=Path,
        metavar="JSON",
        help="take the trainings table's rows of runs with no log.csv from this earlier report.json, "
        "and leave curves.png as it is (step 3 run again on shipped runs whose training logs are gone)",
    )
    args = parser.parse_args(argv)
    runs = {**RUNS, **dict(c.split("=", 1) for c in args.candidate)}
    work, into = args.work, args.into or args.work / "test"
    into.mkdir(parents=True, exist_ok=True)
    from jpseg.synth.dataset import GENERATOR_VERSION

    check_joint(work, args.joint_run)
    rows = {name: score(work, folder) for name, (folder, _) in ROWS.items()}
    joint_confusion = np.array(rows["joint"]["confusion_matrix"]["rows_gt_cols_pred"])
    earlier = json.loads(args.trainings_from.read_text())["trainings"] if args.trainings_from else {}
    trainings = {name: row for name, row in earlier.items() if name in runs}
    for name, run in runs.items():
        if not args.trainings_from or (work / run / "log.csv").is_file():
            trainings[name] = training(work / run)
    report = {
        "generator_version": GENERATOR_VERSION,
        "test_rooms": rows["joint"]["scenes"],
        "rows": {n: {k: v for k, v in r.items() if k != "confusion_matrix"} for n, r in rows.items()},
        "confusion_pairs": confusion_pairs(joint_confusion),
        "trainings": trainings,
        "vote": args.vote or "vertex",
        "geometry_share": args.geometry_share or 0.0,
        "rotations": args.rotations or 1,
        "joint_run": args.joint_run,
    }
    if args.trainings_from:
        measured = [name for name, run in runs.items() if (work / run / "log.csv").is_file()]
        report["curves_note"] = f"they do not show the runs measured here: {', '.join(measured) or 'none'}."
    if (work / "choice.json").is_file():
        report["choice"] = json.loads((work / "choice.json").read_text())
    if args.real is not None:
        real = json.loads(args.real.read_text())
        report["real"] = {
            "scenes": real["scenes"],
            "rows": {
                name: {k: r[k] for k in ("mean_iou", "accuracy", "classes")}
                for name, r in real["rows"].items()
            },
        }
    (into / "report.json").write_text(json.dumps(report, indent=1) + "\n")
    (into / "report.md").write_text(markdown(report))
    if not args.trainings_from:
        plot(work, runs, into / "curves.png")
    shipped = ship(work, report, args.vote, args.geometry_share, args.rotations)
    for name, r in rows.items():
        miou, accuracy = 100 * r["mean_iou"], 100 * r["vertex_accuracy"]
        print(f"{name}: test mIoU {miou:.1f} %, vertex accuracy {accuracy:.1f} %")
    curves = "" if args.trainings_from else ", curves.png"
    print(f"wrote {into / 'report.md'}, report.json{curves}; weights to bundle in {shipped}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
