"""``jpseg view``: labelled scenes in the browser, until Ctrl-C."""

from __future__ import annotations

import sys
from typing import Any

import click

from jpseg import api
from jpseg.cli.main import EXIT_INTERRUPTED, EXIT_TERMINATED, Terminated
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter


@click.command("view")
@dataclass_options(*api.SETTINGS["view"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Look at labelled scenes in the browser: PATHS are labelled PLYs, output roots (every scene
    predicted there, chosen in the panel) or scene folders (their prediction under --out).

    \b
    jpseg predict examples/scene1000_00 && jpseg view jpseg-out
    jpseg view jpseg-out/predictions/scene1000_00_labels.ply --port 8080
    jpseg view scannet/scans/scene0011_00 --out runs/val     # with its ground truth and errors

    The panel switches the layer (the scan's colours, the labels, the confidence, the 2D-only
    labels of backproject --labels, and, where the scene folder has ground truth, the ground truth
    and the errors), hides or highlights classes, and says what a click picked. It serves on
    127.0.0.1 (this machine only) unless --host says otherwise; Ctrl-C stops it. Needs viser:
    pip install 'jpseg[view]'.
    """
    viewer = api.view(reporter=reporter(quiet or as_json), **settings)
    try:
        if as_json:
            print_json({"url": viewer.url, "scenes": viewer.labels})
        elif quiet:
            click.echo(viewer.url)
        else:
            what = viewer.labels[0] if len(viewer.labels) == 1 else f"{len(viewer.labels)} scenes"
            click.echo(f"viewing {what} at {viewer.url} (Ctrl-C stops)")
        sys.stdout.flush()
        viewer.wait()
    except KeyboardInterrupt as stop:
        viewer.stop()
        if not quiet:
            console.print("viewer stopped")
        code = EXIT_TERMINATED if isinstance(stop, Terminated) else EXIT_INTERRUPTED
        raise click.exceptions.Exit(code) from None
    viewer.stop()
