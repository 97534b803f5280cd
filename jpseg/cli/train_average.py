"""``jpseg train average``: average point networks (weight averaging), BatchNorm re-estimated."""

from __future__ import annotations

from typing import Any

import click

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter


@click.command("average")
@dataclass_options(*api.SETTINGS["train average"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Write the mean of point weights files of one network (every tensor averaged), its BatchNorm
    statistics estimated again on training windows.

    \b
    jpseg train average run-a/last.safetensors run-b/last.safetensors --output mean.safetensors \\
        --data-root synth/ --split train --out synth-out --bn-batches 150

    The windows are cut from the split's scenes (and their image features under --out) as the last
    file's training cut them. The written file records the files averaged and the re-estimation.
    """
    result = api.train_average(reporter=reporter(quiet or as_json), **settings)
    if as_json:
        print_json(result)
    elif not quiet:
        bn = (
            f"; BatchNorm re-estimated on {result['bn_batches']} batches of {result['bn_scenes']} scenes"
            if result["bn_batches"]
            else ""
        )
        console.print(f"averaged {result['averaged']} weights files{bn}: {result['output']}")
