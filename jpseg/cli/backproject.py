"""``jpseg backproject``: carry the 2D network's features onto mesh vertices."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import (
    common_options,
    console,
    data_root_option,
    field_option,
    for_each_scene,
    print_json,
    raise_failed,
    reporter,
    scene_id_option,
    select_scenes,
    shard_option,
)
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.stages.options import BackprojectOptions

B = BackprojectOptions


@click.command("backproject")
@click.argument("scenes", nargs=-1)
@click.option(
    "--weights", type=click.Path(path_type=Path), help="Image-network weights [bundled demo weights]."
)
@field_option(
    B, "source", "--source", type=click.Choice(POSE_SOURCES), help="Which rendered view set to use."
)
@click.option("--split", help="Back-project every scene of this split of --data-root.")
@data_root_option
@scene_id_option
@click.option(
    "--out",
    "out_root",
    type=click.Path(path_type=Path),
    help="Output root holding the views; features go beside them [$JPSEG_OUT].",
)
@click.option(
    "--labels",
    is_flag=True,
    help="Also write the 2D-only prediction (the paper's DeepLab baseline) to OUT/predictions-2d/.",
)
@field_option(B, "batch_size", "--batch-size", type=int, help="Views per network batch.")
@field_option(B, "threads", "--threads", type=int, help="Ray-casting threads (0 = all).")
@click.option("--device", default="auto", show_default=True, help="auto, cpu, cuda or cuda:N.")
@shard_option
@click.option("--force", is_flag=True, help="Redo scenes whose features are up to date.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@common_options
def command(
    scenes: tuple[str, ...],
    weights: Path | None,
    source: str,
    split: str | None,
    data_root: Path | None,
    scene_id: str | None,
    out_root: Path | None,
    labels: bool,
    batch_size: int,
    threads: int,
    device: str,
    shard: tuple[int, int] | None,
    force: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Back-project the 2D network's 256-d features (and class probabilities) of every rendered view
    of SCENE... onto its vertices.

    \b
    jpseg render data/scans/scene1000_00 && jpseg backproject data/scans/scene1000_00 --weights best.safetensors
    jpseg backproject --data-root data --split val --weights W --labels && jpseg eval jpseg-out/predictions-2d --split val --data-root data

    Writes OUT/<scene>/features/<source>/{features.npy (N x 256 float16, unit rows, zero where no view
    saw the vertex), probs.npy, counts.npy, features.json, stamp.json}.
    """
    options = BackprojectOptions(
        weights=weights, source=source, labels=labels, batch_size=batch_size, threads=threads
    )
    options.check()
    refs = select_scenes(scenes, data_root, split, scene_id, shard)
    from jpseg.stages import backproject
    from jpseg.stages.common import claim_scene
    from jpseg.train.common import choose_device

    options = replace(options, device=str(choose_device(device)))
    root = output_root(out_root)
    rep = reporter(quiet or as_json)

    def work(scene) -> dict:
        claim_scene(root, scene, force, rep)
        return backproject.run(scene, root, options, force, rep).summary()

    results, failed = for_each_scene(refs, work, rep)
    if as_json:
        print_json(results)
    elif not quiet:
        table = Table(title=f"back-projection ({source} views, weights {options.weights_path()})")
        for col in ("scene", "views", "vertices", "coverage", "seconds", "status"):
            table.add_column(col, justify="left" if col in ("scene", "status") else "right")
        for r in results:
            table.add_row(
                r["scene_id"],
                str(r["views"]),
                f"{r['num_vertices']:,}",
                f"{r['coverage']:.1%}",
                f"{r['seconds']:.1f}",
                "up to date" if r["skipped"] else "done",
            )
        console.print(table)
    raise_failed(failed, len(refs))
