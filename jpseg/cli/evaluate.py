"""``jpseg eval``: score predictions exactly as the ScanNet benchmark does."""

from __future__ import annotations

import math
from typing import Any

import click
from rich.table import Table

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter
from jpseg.evaluate import Evaluation


@click.command("eval")
@dataclass_options(*api.SETTINGS["eval"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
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
    result = api.evaluate(reporter=reporter(quiet or as_json), **settings)
    if as_json:
        print_json(result.to_json())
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
