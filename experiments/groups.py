"""Scores of rows on groups of the test vertices (the investigations' shared loop): per row and
seed, the mean IoU over the classes each group holds."""

from __future__ import annotations

import argparse
import json
import statistics
from collections.abc import Callable
from pathlib import Path

import numpy as np
from budgets import BUDGETS
from paper import claim_work, dumps, recorded, result_path, scores_folder
from report import measured_runs
from tables import Row

from jpseg.evaluate import class_scores, confusion_matrix, read_prediction
from jpseg.io.atomic import write_text
from jpseg.io.layout import features_dir
from jpseg.io.scannet import SceneRef, find_scene, read_split


def held_miou(confusion: np.ndarray) -> float | None:
    """Mean IoU over the classes the counted vertices hold (None when they hold none)."""
    ious = [s.iou for s in class_scores(confusion) if s.tp + s.fn > 0]
    return statistics.mean(ious) if ious else None


def score_groups(
    data: Path,
    folders: dict[str, list[Path]],
    groups: Callable[[SceneRef, np.ndarray], dict[str, np.ndarray]],
) -> dict:
    """Over the test split under ``data``: the scene count, each group's vertex count and share, and
    per row (``folders``: its seeds' prediction folders) each group's mIoU per seed. ``groups`` gives
    a scene's vertex masks by group name from the scene and its ground truth (confusions are summed
    over the scenes, then scored)."""
    scenes = read_split("test", data)
    sizes: dict[str, int] = {}
    confusion: dict[tuple[str, int, str], np.ndarray] = {}
    for scene in scenes:
        ref = find_scene(data, scene)
        truth = ref.ground_truth()
        masks = groups(ref, truth)
        for g, mask in masks.items():
            sizes[g] = sizes.get(g, 0) + int(mask.sum())
        for key, seeds in folders.items():
            for s, folder in enumerate(seeds):
                pred = read_prediction(folder / f"{scene}.txt", len(truth))
                for g, mask in masks.items():
                    c = confusion_matrix(truth[mask], pred[mask]).astype(np.int64)
                    confusion[(key, s, g)] = confusion.get((key, s, g), 0) + c
    total = sum(sizes.values())
    return {
        "scenes": len(scenes),
        "groups": {g: {"vertices": n, "share": n / total} for g, n in sizes.items()},
        "rows": {
            key: {g: [held_miou(confusion[(key, s, g)]) for s in range(len(seeds))] for g in sizes}
            for key, seeds in folders.items()
        },
    }


def by_view_sets(
    work: Path,
    folders: dict[str, list[Path]],
    sets: dict[str, tuple[str, str]],
    split: Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]],
) -> dict:
    """The rows' scores (``folders``: each row's seeds' predictions) on groups of the test vertices
    drawn from the views that saw them: ``sets`` names each view set's output root under
    ``WORK/out`` and its pose source, ``split`` turns the sets' per-vertex view counts
    (``backproject``'s ``counts.npy``) into the groups' masks. Gives each group's size, share and
    mean views per vertex in every set."""
    views: dict[tuple[str, str], int] = {}

    def groups(ref: SceneRef, truth: np.ndarray) -> dict[str, np.ndarray]:
        counts = {
            name: np.load(features_dir(work / "out" / root, ref.id, source) / "counts.npy")
            for name, (root, source) in sets.items()
        }
        masks = split(counts)
        for g, mask in masks.items():
            for name in sets:
                views[(g, name)] = views.get((g, name), 0) + int(counts[name][mask].sum())
        return masks

    result = score_groups(work / "data", folders, groups)
    for g, group in result["groups"].items():
        group["views_per_vertex"] = {name: views[(g, name)] / max(group["vertices"], 1) for name in sets}
    return result


def recorded_rows(
    work: Path, results: Path, rows: tuple[Row, ...]
) -> tuple[dict[str, dict], dict[str, list[Path]]]:
    """Each row's result under ``results`` (``results/<budget>``) and its seeds' prediction folders
    under ``work`` (the seeds the result lists); a row not run, or a folder missing, ends the
    investigation with one line."""
    missing = [f"{row.table}/{row.key}" for row in rows if not result_path(results, row).exists()]
    if missing:
        raise SystemExit(
            f"{results}: no result yet for {', '.join(missing)} (run experiments/paper.py first)"
        )
    try:
        made = {row.key: recorded(result_path(results, row)) for row in rows}
    except ValueError as exc:
        raise SystemExit(str(exc)) from None
    folders = {
        row.key: [scores_folder(work, row) / f"seed{s}" / "predictions" for s in made[row.key]["seeds"]]
        for row in rows
    }
    gone = next((f for seeds in folders.values() for f in seeds if not f.is_dir()), None)
    if gone is not None:
        raise SystemExit(f"{gone}: no predictions there (run experiments/paper.py with this --work)")
    return made, folders


def write_investigation(results: Path, name: str, result: dict) -> Path:
    """``results/investigations/<name>.json`` (atomically), which report.py shows."""
    path = results / "investigations" / f"{name}.json"
    write_text(path, dumps(result))
    return path


def investigation_args(doc: str, argv: list[str] | None) -> tuple[Path, Path]:
    """An investigation's command line (``--work`` and ``--budget``): paper.py's work folder and
    ``experiments/results/<budget>``."""
    parser = argparse.ArgumentParser(description=doc.split("\n")[0])
    parser.add_argument("--work", type=Path, required=True, help="paper.py's --work folder")
    parser.add_argument("--budget", default="cpu", choices=list(BUDGETS))
    args = parser.parse_args(argv)
    if not (args.work / "budget.json").is_file():
        parser.error(f"{args.work}: not a paper.py work folder (no budget.json)")
    problem = claim_work(args.work, BUDGETS[args.budget])  # (it exists: only compared)
    if problem:
        parser.error(problem)
    return args.work, Path(__file__).resolve().parent / "results" / args.budget


def investigate(
    doc: str,
    argv: list[str] | None,
    name: str,
    rows: tuple[Row, ...],
    measure: Callable[[Path, dict[str, list[Path]], dict[str, dict]], dict],
) -> int:
    """An investigation's ``main``: its command line, ``measure(work, folders, made)`` (``folders``:
    each row's seeds' predictions; ``made``: each row's result) written as ``<name>.json``, where
    report.py shows it, and printed. A file that is missing or does not read ends it with one line."""
    work, results = investigation_args(doc, argv)
    made, folders = recorded_rows(work, results, rows)
    try:
        result = {
            **measure(work, folders, made),
            "measured_from": measured_runs({f"{row.table}/{row.key}": made[row.key] for row in rows}),
        }
    except (OSError, ValueError) as exc:
        raise SystemExit(f"{name}: {exc}") from None
    write_investigation(results, name, result)
    print(json.dumps(result, indent=1))
    return 0
