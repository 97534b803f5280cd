"""``jpseg eval``: score predictions exactly as the ScanNet benchmark does."""

from __future__ import annotations

import math
from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import common_options, console, data_root_option, print_json, reporter
from jpseg.evaluate import Evaluation
from jpseg.stages.evaluate import run
from jpseg.stages.options import EvaluateOptions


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
    "--output-file",
    type=click.Path(path_type=Path),
    help="Where to write the report [reports/<PRED name>.txt beside PRED, plus .json].",
)
@click.option(
    "--partial",
    is_flag=True,
    help="With --split: score the scenes that have predictions (and are in the data root), skip the rest.",
)
@click.option("--json", "as_json", is_flag=True, help="Print the results as JSON on stdout.")
@common_options
def command(
    pred: Path | None,
    gt_dir: Path | None,
    split: str | None,
    data_root: Path | None,
    out_root: Path | None,
    output_file: Path | None,
    partial: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Score predictions (PRED: a folder of <scene>.txt or <scene>_labels.ply) against ground truth.

    \b
    jpseg eval preds/ --gt gt_txt/                       # ground-truth .txt files, as the official script
    jpseg eval --split val --data-root scannet           # ./jpseg-out/predictions against the val scenes

    Counts exactly as ScanNet's evaluate_semantic_label.py; a class with no ground truth and no
    prediction gets IoU NaN and is left out of the mean (the official script stops there); a
    prediction that is not a nyu40 id (0-40) counts as wrong, as there, with a warning (ground
    truth that is not one is ignored, as there, with a warning). The report goes beside PRED
    (reports/), never into it: PRED stays what the benchmark takes; an --output-file inside PRED
    or over a file being read is refused.
    """
    options = EvaluateOptions(
        pred=pred,
        gt=gt_dir,
        split=split,
        data_root=data_root,
        out=out_root,
        output_file=output_file,
        partial=partial,
    )
    result = run(options, reporter(quiet or as_json))
    if as_json:
        print_json(result.evaluation.to_json())
    elif not quiet:
        _print_table(result.evaluation)
        console.print(f"wrote {result.report} and {result.json.name}")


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
