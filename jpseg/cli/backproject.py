"""``jpseg backproject``: carry the 2D network's features onto mesh vertices."""

from __future__ import annotations

from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import common_options, console, data_root_option, print_json, reporter
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.io.scannet import data_root_from, resolve_scenes
from jpseg.train.common import choose_device
from jpseg.weights import BUNDLED_IMAGE, bundled_weights


@click.command("backproject")
@click.argument("scenes", nargs=-1)
@click.option(
    "--weights", type=click.Path(path_type=Path), help="Image-network weights [bundled demo weights]."
)
@click.option("--source", type=click.Choice(POSE_SOURCES), default="synthetic", show_default=True,
              help="Which rendered view set to use.")  # fmt: skip
@click.option("--split", help="Back-project every scene of this split of --data-root.")
@data_root_option
@click.option("--out", "out_root", type=click.Path(path_type=Path),
              help="Output root holding the views; features go beside them [$JPSEG_OUT].")  # fmt: skip
@click.option("--labels", is_flag=True,
              help="Also write the 2D-only prediction (the paper's DeepLab baseline) to OUT/predictions-2d/.")  # fmt: skip
@click.option(
    "--batch-size", type=click.IntRange(1), default=8, show_default=True, help="Views per network batch."
)
@click.option(
    "--threads", type=click.IntRange(0), default=0, show_default=True, help="Ray-casting threads (0 = all)."
)
@click.option("--device", default="auto", show_default=True, help="auto, cpu, cuda or cuda:N.")
@click.option("--force", is_flag=True, help="Redo scenes whose features are up to date.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@common_options
def command(scenes: tuple[str, ...], weights: Path | None, source: str, split: str | None, data_root: Path | None,
            out_root: Path | None, labels: bool, batch_size: int, threads: int, device: str, force: bool,
            as_json: bool, quiet: bool) -> None:  # fmt: skip
    """Back-project the 2D network's 256-d features (and class probabilities) of every rendered view
    of SCENE... onto its vertices.

    \b
    jpseg render data/scene1000_00 && jpseg backproject data/scene1000_00 --weights best.safetensors
    jpseg backproject --data-root data --split val --weights W --labels && jpseg eval jpseg-out/predictions-2d --split val --data-root data

    Writes OUT/<scene>/features/<source>/{features.npy (N x 256 float16, unit rows, zero where no view
    saw the vertex), probs.npy, counts.npy, features.json}.
    """
    from jpseg.stages.backproject import BackprojectOptions, backproject_scene

    if not scenes and not split:
        raise click.UsageError("give SCENE... or --split")
    weights = weights or bundled_weights(BUNDLED_IMAGE)
    refs = resolve_scenes(scenes, data_root_from(data_root), split)
    root = output_root(out_root)
    options = BackprojectOptions(source=source, labels=labels, batch_size=batch_size, threads=threads)
    rep = reporter(quiet or as_json)
    dev = choose_device(device)
    results = [backproject_scene(s, root, weights, options, dev, force, rep).summary() for s in refs]
    if as_json:
        print_json(results)
        return
    if quiet:
        return
    table = Table(title=f"back-projection ({source} views, weights {weights})")
    for col in ("scene", "views", "vertices", "coverage", "seconds", "status"):
        table.add_column(col, justify="left" if col in ("scene", "status") else "right")
    for r in results:
        table.add_row(r["scene_id"], str(r["views"]), f"{r['num_vertices']:,}", f"{r['coverage']:.1%}",
                      f"{r['seconds']:.1f}", "up to date" if r["skipped"] else "done")  # fmt: skip
    console.print(table)
