"""``jpseg backproject``: carry the 2D network's features onto mesh vertices."""

from __future__ import annotations

from typing import Any

import click
from rich.table import Table

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter


@click.command("backproject")
@dataclass_options(*api.SETTINGS["backproject"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Back-project the 2D network's 256-d features (and class probabilities) of every rendered view
    of PATHS... onto their vertices.

    \b
    jpseg render data/scans/scene1000_00
    jpseg backproject data/scans/scene1000_00 --weights best.safetensors
    jpseg backproject --data-root data --split val --weights W --labels
    jpseg eval jpseg-out/predictions-2d --split val --data-root data

    Writes OUT/<scene>/features/<source>/{features.npy (N x 256 float16, unit rows, zero where no
    view saw the vertex), probs.npy, counts.npy, features.json, stamp.json}.
    """
    results = api.backproject(reporter=reporter(quiet or as_json), **settings)
    if as_json:
        print_json(results.summaries)
    elif not quiet:
        weights = settings["weights"] or "bundled demo"
        table = Table(title=f"back-projection ({settings['source']} views, weights {weights})")
        for col in ("scene", "views", "vertices", "coverage", "seconds", "status"):
            table.add_column(col, justify="left" if col in ("scene", "status") else "right")
        for r in results.summaries:
            table.add_row(
                r["scene_id"],
                str(r["views"]),
                f"{r['num_vertices']:,}",
                f"{r['coverage']:.1%}",
                f"{r['seconds']:.1f}",
                "up to date" if r["skipped"] else "done",
            )
        console.print(table)
    results.raise_failed()
