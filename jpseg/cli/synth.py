"""``jpseg synth``: generate ScanNet-like scenes in the ScanNet layout."""

from __future__ import annotations

from pathlib import Path

import click

from jpseg.cli.common import SEED, Finite, common_options, console, print_json, reporter


def _fraction(split: str, default: float | None, note: str = ""):
    return click.option(
        f"--{split}",
        f"{split}_f",
        type=Finite(0, 1),
        default=default,
        show_default=default is not None,
        help=f"Fraction of the scenes in the {split} split{note}.",
    )


@click.command("synth")
@click.argument("out_dir", type=click.Path(path_type=Path))
@click.option(
    "--scenes", "-n", type=click.IntRange(min=1), default=20, show_default=True, help="Number of scenes."
)
@click.option(
    "--seed",
    type=SEED,
    default=0,
    show_default=True,
    help="Random seed; the same seed gives the same bytes.",
)
@_fraction("train", None, " [default: the rest]")
@_fraction("val", 0.2)
@_fraction("test", 0.1)
@click.option(
    "--sens",
    is_flag=True,
    help="Also write <id>.sens with colour and depth rendered along the trajectory (slow: about 1 s per frame on 2 cores).",
)
@click.option(
    "--spacing",
    type=Finite(0.01, 0.5),
    help="Mesh grid spacing in metres (default: 2-2.8 cm, as vh_clean_2).",
)
@click.option(
    "--frames",
    type=click.IntRange(min=1),
    help="Trajectory frames per scene (default: from the path length).",
)
@click.option(
    "--force",
    is_flag=True,
    help="Regenerate scenes that are already there, also over scenes made with another seed or settings.",
)
@click.option("--json", "as_json", is_flag=True, help="Print a summary of every scene as JSON on stdout.")
@common_options
def command(
    out_dir: Path,
    scenes: int,
    seed: int,
    train_f: float | None,
    val_f: float,
    test_f: float,
    sens: bool,
    spacing: float | None,
    frames: int | None,
    force: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Generate SCENES ScanNet-like rooms under OUT_DIR/scans/ and the split lists scannetv2_{train,val,test}.txt in OUT_DIR.

    \b
    jpseg synth data --scenes 20 --seed 0
    jpseg render --data-root data --split val

    Scene ids run from scene1000_00 upward; every OUT_DIR/scans/<id>/ folder holds the ScanNet files of
    a scan. A rerun completes the data set; it refuses to write over scenes made with other settings
    unless told --force.
    """
    train_f = max(0.0, 1.0 - val_f - test_f) if train_f is None else train_f
    from jpseg.synth import SynthSettings, generate_dataset

    settings = SynthSettings(scenes, seed, (train_f, val_f, test_f), sens, spacing, frames)
    summary = generate_dataset(out_dir, settings, force, reporter(quiet or as_json))
    if as_json:
        print_json(summary)
    elif not quiet:
        counts = [s["vertices"] for s in summary["scenes"].values()]
        console.print(
            f"{len(counts)} scenes in {out_dir} ({summary['generated']} generated, {summary['skipped']} "
            "already there); "
            f"vertices min {min(counts)}, median {int(sorted(counts)[len(counts) // 2])}, max {max(counts)}; "
            + ", ".join(f"{k} {v}" for k, v in summary["splits"].items())
        )
