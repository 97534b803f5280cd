"""The evaluate stage: pair a folder of predictions with ground truth (a folder of ``<id>.txt`` as
the official script takes, or the scenes of a split), score them exactly as ScanNet's evaluator
(:mod:`jpseg.evaluate`) and write the report beside the predictions folder, never into it (the
benchmark takes that folder as it is): ``<parent>/reports/<folder name>.txt`` in the official
layout and ``.json``."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from jpseg.errors import InputError
from jpseg.evaluate import Evaluation, evaluate, official_report, prediction_files
from jpseg.io.atomic import write_json, write_text
from jpseg.io.benchmark import read_labels
from jpseg.io.scannet import data_root_from, split_scenes
from jpseg.progress import NULL, Reporter
from jpseg.stages.options import EvaluateOptions


@dataclass
class EvaluateResult:
    evaluation: Evaluation
    report: Path
    json: Path
    skipped: list[str]  # split scenes without a prediction or missing from the data root (--partial)


def run(options: EvaluateOptions, reporter: Reporter = NULL) -> EvaluateResult:
    """Score the predictions and write the reports."""
    options.check()
    pred_dir = options.pred_dir()
    preds = prediction_files(pred_dir)
    skipped: list[str] = []
    if options.gt is not None:
        gt_dir = Path(options.gt)
        if not preds:
            raise InputError("no prediction files (<scene>.txt or <scene>_labels.ply)", pred_dir)
        missing = [sid for sid in preds if not (gt_dir / f"{sid}.txt").is_file()]
        if missing:
            raise InputError(f"prediction for {missing[0]} has no ground-truth file"
                             + (f" ({len(missing)} scenes in all)" if len(missing) > 1 else ""), gt_dir / f"{missing[0]}.txt")  # fmt: skip
        pairs = [(sid, p, lambda sid=sid: read_labels(gt_dir / f"{sid}.txt")) for sid, p in preds.items()]
    else:
        absent: list[str] | None = [] if options.partial else None
        scenes = split_scenes(options.split, data_root_from(options.data_root), absent)
        unpredicted = [s.id for s in scenes if s.id not in preds]
        if unpredicted and not options.partial:
            raise InputError(f"no prediction for {len(unpredicted)} of {len(scenes)} {options.split} scenes (first: "
                             f"{unpredicted[0]}); use --partial to score the others", pred_dir)  # fmt: skip
        skipped = (absent or []) + unpredicted
        if absent:
            reporter.warn(
                f"skipping {len(absent)} {options.split} scenes missing from the data root (first: {absent[0]})"
            )
        if unpredicted:
            reporter.warn(f"skipping {len(unpredicted)} {options.split} scenes without predictions")
        pairs = [(s.id, preds[s.id], s.ground_truth) for s in scenes if s.id in preds]
        if not pairs:
            raise InputError(f"no {options.split} scene has a prediction", pred_dir)
    result = evaluate(pairs, reporter, total=len(pairs))
    report, json_path = options.report_paths()
    write_text(report, official_report(result))
    write_json(json_path, result.to_json())
    if result.foreign_ids:
        path, count, total, example = result.foreign_ids[0]
        more = f" (and {len(result.foreign_ids) - 1} more files)" if len(result.foreign_ids) > 1 else ""
        reporter.warn(f"{path}: {count} of {total} predictions are not nyu40 ids (0-40), e.g. {example}{more}; "
                      "they count as wrong for their vertices' classes, as in the official script")  # fmt: skip
    if result.absent_classes:
        reporter.warn(f"no ground truth and no prediction for: {', '.join(result.absent_classes)}; "
                      "IoU NaN, left out of the mean")  # fmt: skip
    return EvaluateResult(result, report, json_path, skipped)
