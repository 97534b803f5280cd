"""``jpseg render``: views of scenes from scan (SfM) or synthetic poses."""

from __future__ import annotations

from typing import Any

import click
from rich.table import Table

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter


@click.command("render")
@dataclass_options(*api.SETTINGS["render"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Render PATHS... (scene folders or mesh files) into colour, label and depth images.

    \b
    jpseg render data/scans/scene1000_00                  # synthetic poses, greedy coverage
    jpseg render data/scans/scene1000_00 --source sfm     # every 20th scan frame
    jpseg render --data-root data --split val --max-views 50
    """
    results = api.render(reporter=reporter(quiet or as_json), **settings)
    if as_json:
        print_json(results.summaries)
    elif not quiet:
        table = Table(title=f"{settings['poses']} views under {results.root}")
        for col in ("scene", "candidates", "valid", "views", "vertex coverage", "seconds", ""):
            table.add_column(col)
        for r in results.summaries:
            table.add_row(
                r["scene_id"],
                str(r["candidates"]),
                str(r["valid"]),
                str(r["views"]),
                f"{100 * r['coverage']:.1f} %",
                f"{r['seconds']:.1f}",
                "up to date" if r["skipped"] else "",
            )
        console.print(table)
    results.raise_failed()
