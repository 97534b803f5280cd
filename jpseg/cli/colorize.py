"""``jpseg colorize``: colour a mesh by its labels."""

from __future__ import annotations

from typing import Any

import click
from rich.table import Table

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options
from jpseg.cli.output import console, stdout_console


@click.command("colorize")
@dataclass_options(*api.SETTINGS["colorize"])
@common_options
def command(quiet: bool, **settings: Any) -> None:
    """Colour MESH (a labelled PLY, or any mesh with --labels) with ScanNet's NYU40 palette.

    \b
    jpseg colorize scene_labels.ply -o colored.ply
    jpseg colorize scene.ply --labels scene.txt -o colored.ply
    jpseg colorize scene_labels.ply --preview scene.png
    jpseg colorize scene_labels.ply --preview unsure.png --confidence   # dark = low confidence
    jpseg colorize --legend
    """
    result = api.colorize(**settings)
    if result.legend is not None:
        table = Table(title="NYU40 palette")
        for col in ("id", "class", "rgb", ""):
            table.add_column(col)
        for i, name, (r, g, b) in result.legend:
            table.add_row(str(i), name, f"{r:3d} {g:3d} {b:3d}", f"[on rgb({r},{g},{b})]      [/]")
        stdout_console.print(table)
    if not quiet:
        if result.output is not None:
            console.print(f"wrote {result.output} ({result.vertices} vertices)")
        if result.preview is not None:
            console.print(f"wrote {result.preview}")
