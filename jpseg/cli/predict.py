"""``jpseg predict``: label every vertex of one or more scenes, running missing stages on the way."""

from __future__ import annotations

from typing import Any

import click

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter
from jpseg.io.layout import predictions_dir


@click.command("predict")
@dataclass_options(*api.SETTINGS["predict"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Label every vertex of the scenes in PATHS (mesh files, scene folders, globs) and/or --split.

    \b
    jpseg predict scene.ply                       # a bare mesh: metres, z up
    jpseg predict mesh.ply --up y --scale 0.001   # a y-up mesh in millimetres (GLB files are y-up)
    jpseg predict scans/scene0011_00              # a ScanNet scene folder
    jpseg predict --data-root scannet --split val --continue
    for s in scannet/scans/*/; do jpseg predict "$s" --continue; done

    Writes <out>/predictions/<id>.txt (one nyu40 id per vertex, the ScanNet benchmark format),
    <id>_labels.ply (in the input's own frame and units) and <id>.json. Missing earlier stages
    (synthetic-view render, back-projection) run first and are kept under <out>/<id>/; each is
    reused only when it was made from the same inputs and settings.
    """
    results = api.predict(reporter=reporter(quiet or as_json), **settings)
    where = predictions_dir(results.root)
    if as_json:
        print_json({"predictions": str(where), "scenes": results.summaries, "failed": results.failed})
    elif not quiet:
        console.print(f"wrote predictions of {len(results.summaries)} scenes to {where}")
    results.raise_failed()
