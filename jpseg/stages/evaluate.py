"""The evaluate stage: pair a folder of predictions with ground truth (a folder of ``<id>.txt`` as
the official script takes, or the scenes of a split), score them exactly as ScanNet's evaluator
(:mod:`jpseg.evaluate`) and write the report beside the predictions folder, never into it (the
benchmark takes that folder as it is): ``<parent>/reports/<folder name>.txt`` in the official
layout and ``.json``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jpseg.errors import InputError, OptionError
from jpseg.evaluate import Evaluation, GroundTruth, evaluate, official_report, prediction_files
from jpseg.io.atomic import same_file, write_json, write_text
from jpseg.io.mesh import vertex_count
from jpseg.io.scannet import (
    AGGREGATION_SUFFIX,
    LABELS_SUFFIX,
    SEGS_SUFFIX,
    SceneRef,
    data_root_from,
    split_scenes,
)
from jpseg.progress import NULL, Reporter
from jpseg.stages.options import EvaluateOptions


@dataclass
class EvaluateResult:
    """The scores, where their reports went, and the split scenes left out."""

    evaluation: Evaluation
    report: Path
    json: Path
    skipped: list[str]  # split scenes without a prediction or missing from the data root (--partial)

    def to_json(self) -> dict:
        """The scores as ``jpseg eval --json`` prints them (and the report's JSON holds)."""
        return self.evaluation.to_json()


def run(options: EvaluateOptions, reporter: Reporter = NULL) -> EvaluateResult:
    """Score the predictions and write the reports."""
    options.check()
    pred_dir = options.pred_dir()
    preds = prediction_files(pred_dir)
    skipped: list[str] = []
    if options.gt is not None:
        gt_dir = Path(options.gt)
        if not gt_dir.is_dir():
            raise InputError(
                "is a file, not a folder (--gt takes a folder of <scene>.txt files)"
                if gt_dir.exists()
                else "ground-truth folder does not exist",
                gt_dir,
            )
        if not preds:
            raise InputError("no prediction files (<scene>.txt or <scene>_labels.ply)", pred_dir)
        missing = [sid for sid in preds if not (gt_dir / f"{sid}.txt").is_file()]
        if missing:
            raise InputError(
                f"prediction for {missing[0]} has no ground-truth file"
                + (f" ({len(missing)} scenes in all)" if len(missing) > 1 else ""),
                gt_dir / f"{missing[0]}.txt",
            )
        pairs = [(sid, p, GroundTruth(gt_dir / f"{sid}.txt")) for sid, p in preds.items()]
        inputs = [gt.path for _, _, gt in pairs]
    else:
        absent: list[str] | None = [] if options.partial else None
        data_root = data_root_from(options.data_root)
        scenes = split_scenes(options.split, data_root, absent)
        unpredicted = [s.id for s in scenes if s.id not in preds]
        if unpredicted and not options.partial:
            raise InputError(
                f"no prediction for {len(unpredicted)} of {len(scenes)} {options.split} scenes (first: "
                f"{unpredicted[0]}); use --partial to score the others",
                pred_dir,
            )
        skipped = (absent or []) + unpredicted
        if absent:
            reporter.warn(
                f"skipping {len(absent)} {options.split} scenes missing from the data root (first: "
                f"{absent[0]})"
            )
        if unpredicted:
            reporter.warn(f"skipping {len(unpredicted)} {options.split} scenes without predictions")
        pairs = [(s.id, preds[s.id], _scene_ground_truth(s)) for s in scenes if s.id in preds]
        if not pairs:
            raise InputError(f"no {options.split} scene has a prediction", pred_dir)
        inputs = [data_root / f"scannetv2_{options.split}.txt"] + [
            f
            for s in scenes
            if s.id in preds
            for f in (s.mesh_path, s.file(SEGS_SUFFIX), s.file(AGGREGATION_SUFFIX), s.file(LABELS_SUFFIX))
            if f
        ]
    report, json_path = options.report_paths()
    _check_report_paths(report, json_path, pred_dir, [p for _, p, _ in pairs] + inputs, options.output_file)
    result = evaluate(pairs, reporter, total=len(pairs))
    write_text(report, official_report(result))
    write_json(json_path, result.to_json())
    _warn_foreign(
        reporter,
        result.foreign_ids,
        "predictions",
        "they count as wrong for their vertices' classes, as in the official script",
    )
    _warn_foreign(
        reporter,
        result.foreign_gt_ids,
        "ground-truth labels",
        "their vertices are not counted, as in the official script",
    )
    if result.absent_classes:
        reporter.warn(
            f"no ground truth and no prediction for: {', '.join(result.absent_classes)}; "
            "IoU NaN, left out of the mean"
        )
    return EvaluateResult(result, report, json_path, skipped)


def _warn_foreign(
    reporter: Reporter, found: list[tuple[Path, int, int, int]], what: str, effect: str
) -> None:
    """One warning line for the files holding ids outside nyu40's 0..40 (the first named)."""
    if not found:
        return
    path, count, total, example = found[0]
    more = f" (and {len(found) - 1} more files)" if len(found) > 1 else ""
    reporter.warn(
        f"{path}: {count} of {total} {what} are not nyu40 ids (0-40), e.g. {example}{more}; {effect}"
    )


def _check_report_paths(
    report: Path, json_path: Path, pred_dir: Path, inputs: list[Path], output_file: Path | None
) -> None:
    """Refuse a report (or its JSON) inside the predictions folder or replacing a file being read:
    a usage error naming --output-file when it was given."""
    for path in (report, json_path):
        if path.resolve().is_relative_to(pred_dir.resolve()):
            problem = (
                f"{path} is inside the predictions folder {pred_dir} "
                "(the report goes beside it, never into it)"
            )
        else:
            hit = next((p for p in inputs if same_file(path, p)), None) if path.exists() else None
            if hit is None:
                continue
            problem = f"{path} would replace the input file {hit}"
        if output_file is not None:
            raise OptionError("--output-file", problem)
        raise InputError(f"the default report {problem}; pass --output-file", pred_dir)


def _scene_ground_truth(scene: SceneRef) -> GroundTruth:
    """A split scene's ground truth (segs + aggregation, else labels.ply), checked against the
    vertex count of the scene's mesh so that a ground truth of another mesh is named as such."""
    source = scene.ground_truth_file() or scene.folder or scene.mesh_path

    def load() -> np.ndarray:
        gt = scene.ground_truth()
        vertices = vertex_count(scene.mesh_path)
        if gt.size != vertices:
            held = "segment indices" if source.name.endswith(SEGS_SUFFIX) else "labelled vertices"
            raise InputError(
                f"{gt.size} {held} but the mesh {scene.mesh_path} has {vertices} vertices", source
            )
        return gt

    return GroundTruth(source, load)
