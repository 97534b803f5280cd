"""``jpseg synth``: generate ScanNet-like scenes in the ScanNet layout."""

from __future__ import annotations

from typing import Any

import click

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter


@click.command("synth")
@dataclass_options(*api.SETTINGS["synth"])
@json_option
@common_options
def command(as_json: bool, quiet: bool, **settings: Any) -> None:
    """Generate SCENES ScanNet-like rooms under OUT_DIR/scans/ and the split lists
    scannetv2_{train,val,test}.txt in OUT_DIR.

    \b
    jpseg synth data --scenes 20 --seed 0
    jpseg render --data-root data --split val

    Scene ids run from scene1000_00 upward; every OUT_DIR/scans/<id>/ folder holds the ScanNet files
    of a scan. A rerun completes the data set; it refuses to write over scenes made with other
    settings unless told --force.
    """
    summary = api.synth(reporter=reporter(quiet or as_json), **settings)
    if as_json:
        print_json(summary)
    elif not quiet:
        counts = [s["vertices"] for s in summary["scenes"].values()]
        console.print(
            f"{len(counts)} scenes in {settings['out_dir']} ({summary['generated']} generated, "
            f"{summary['skipped']} already there); vertices min {min(counts)}, median "
            f"{int(sorted(counts)[len(counts) // 2])}, max {max(counts)}; "
            + ", ".join(f"{k} {v}" for k, v in summary["splits"].items())
        )
