"""``jpseg train image``: train the 2D segmentation network on rendered views."""

from __future__ import annotations

import math
from typing import Any

import click

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter


@click.command("image")
@dataclass_options(*api.SETTINGS["train image"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Train the 2D network on the rendered colour + label views of PATHS (or a --split).

    \b
    jpseg render --data-root synth --split train && jpseg render --data-root synth --split val
    jpseg train image --data-root synth --epochs 20 --image-size 160x120
    jpseg train image --data-root synth --resume            # continue after an interruption

    Each epoch ends with the 2D val mIoU; the run keeps best.safetensors and last.safetensors.
    """
    result = api.train_image(reporter=reporter(quiet or as_json), **settings)
    if as_json:
        print_json(result)
    elif not quiet:
        best = result.get("best_val_miou")
        base = (result.get("majority_baseline") or {}).get("miou")
        console.print(
            f"trained {result['steps']} steps on {result['train_views']} views; last loss "
            f"{result.get('last_loss') or float('nan'):.4f}"
            + (f"; best val mIoU {best:.4f}" if best is not None else "")
            + (f" (majority-class baseline {base:.4f})" if base is not None and not math.isnan(base) else "")
            + f"; weights in {result['run_dir']}"
        )
