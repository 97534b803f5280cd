"""``jpseg eval``: score predictions exactly as the ScanNet benchmark does."""

from __future__ import annotations

import math
from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import common_options, console, data_root_option, print_json, reporter
from jpseg.errors import InputError
from jpseg.evaluate import RESULT_FILE, Evaluation, evaluate, official_report, prediction_files
from jpseg.io.atomic import write_json, write_text
from jpseg.io.benchmark import read_labels
from jpseg.io.layout import output_root, predictions_dir
from jpseg.io.scannet import data_root_from, split_scenes


@click.command("eval")
@click.argument("pred", required=False, type=click.Path(path_type=Path))
@click.option(
    "--gt", "gt_dir", type=click.Path(path_type=Path), help="Folder of ground-truth <scene>.txt files."
)
@click.option("--split", help="Take ground truth from the scenes of this split.")
@data_root_option
@click.option(
    "--out",
    "out_root",
    type=click.Path(path_type=Path),
    help="Output root whose predictions/ is PRED's default [$JPSEG_OUT].",
)
@click.option(
    "--output-file", type=click.Path(path_type=Path), help=f"Where to write the report [PRED/{RESULT_FILE}]."
)
@click.option(
    "--partial", is_flag=True, help="With --split: score the scenes that have predictions, skip the rest."
)
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON on stdout.")
@common_options
def command(pred: Path | None, gt_dir: Path | None, split: str | None, data_root: Path | None, out_root: Path | None,
            output_file: Path | None, partial: bool, as_json: bool, quiet: bool) -> None:  # fmt: skip
    """Score predictions (PRED: a folder of <scene>.txt or <scene>_labels.ply) against ground truth.

    \b
    jpseg eval preds/ --gt gt_txt/         # ground-truth .txt files, as the official script
    jpseg eval --split val                 # predictions from ./jpseg-out/predictions, GT from the scenes

    Counts exactly as ScanNet's evaluate_semantic_label.py; a class with no ground truth and no
    prediction gets IoU NaN and is left out of the mean (the official script stops there).
    """
    if (gt_dir is None) == (split is None):
        raise click.UsageError("give exactly one of --gt DIR or --split NAME")
    pred_dir = pred if pred is not None else predictions_dir(output_root(out_root))
    preds = prediction_files(pred_dir)
    rep = reporter(quiet or as_json)
    if gt_dir is not None:
        if not preds:
            raise InputError("no prediction files (<scene>.txt or <scene>_labels.ply)", pred_dir)
        missing = [sid for sid in preds if not (gt_dir / f"{sid}.txt").is_file()]
        if missing:
            raise InputError(f"prediction for {missing[0]} has no ground-truth file"
                             + (f" ({len(missing)} scenes in all)" if len(missing) > 1 else ""), gt_dir / f"{missing[0]}.txt")  # fmt: skip
        pairs = [(sid, p, lambda sid=sid: read_labels(gt_dir / f"{sid}.txt")) for sid, p in preds.items()]
    else:
        scenes = split_scenes(split, data_root_from(data_root))
        missing = [s.id for s in scenes if s.id not in preds]
        if missing and not partial:
            raise InputError(f"no prediction for {len(missing)} of {len(scenes)} {split} scenes (first: {missing[0]}); "
                             "use --partial to score the others", pred_dir)  # fmt: skip
        if missing:
            rep.warn(f"skipping {len(missing)} {split} scenes without predictions")
        pairs = [(s.id, preds[s.id], s.ground_truth) for s in scenes if s.id in preds]
    result = evaluate(pairs, rep, total=len(pairs))
    report_path = output_file or pred_dir / RESULT_FILE
    write_text(report_path, official_report(result))
    data = result.to_json()
    json_path = report_path.with_suffix(".json")
    if json_path == report_path:
        json_path = report_path.with_name(report_path.name + ".summary.json")
    write_json(json_path, data)
    if result.absent_classes:
        rep.warn(f"no ground truth and no prediction for: {', '.join(result.absent_classes)}; "
                 "IoU NaN, left out of the mean")  # fmt: skip
    if as_json:
        print_json(data)
    elif not quiet:
        _print_table(result)
        console.print(f"wrote {report_path} and {json_path.name}")


def _print_table(result: Evaluation) -> None:
    table = Table(title=f"ScanNet semantic labels, {len(result.scenes)} scenes", title_justify="left")
    for col in ("class", "id", "IoU", "tp", "fp", "fn"):
        table.add_column(col, justify="left" if col == "class" else "right")
    for s in result.scores:
        iou = "nan" if math.isnan(s.iou) else f"{s.iou:.3f}"
        table.add_row(s.name, str(s.nyu40_id), iou, str(s.tp), str(s.fp), str(s.fn))
    table.add_section()
    table.add_row("[bold]mean", "", f"[bold]{result.miou:.3f}", "", "", "")
    console.print(table)
