"""``jpseg render``: views of scenes from scan (SfM) or synthetic poses."""

from __future__ import annotations

from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import common_options, console, data_root_option, print_json, reporter, size_option
from jpseg.errors import InputError
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.io.scannet import data_root_from, resolve_scenes
from jpseg.render.cameras import HEIGHT, WIDTH
from jpseg.render.images import SHADINGS
from jpseg.stages.render import RenderOptions, render_scene


@click.command("render")
@click.argument("scenes", nargs=-1)
@data_root_option
@click.option("--split", help="Render every scene of this split of --data-root (train, val, test).")
@click.option(
    "--poses",
    type=click.Choice(POSE_SOURCES),
    default="synthetic",
    show_default=True,
    help="Scan poses (.sens or pose/) or the paper's 2700 synthetic candidates + greedy coverage.",
)
@click.option(
    "--out", "out_root", type=click.Path(path_type=Path), help="Output root [$JPSEG_OUT, ./jpseg-out]."
)
@click.option("--frame-skip", type=int, default=20, show_default=True, help="SfM: use every N-th frame.")
@click.option(
    "--intrinsics",
    type=click.Choice(["depth", "color"]),
    default="depth",
    show_default=True,
    help="Which scan camera's intrinsics to use (rescaled to the image size).",
)
@click.option(
    "--shading",
    type=click.Choice(SHADINGS),
    default="smooth",
    show_default=True,
    help="smooth: barycentric vertex colours; flat: mean face colour (the reference renderer).",
)
@click.option("--max-views", type=int, help="Synthetic: keep at most N views (greedy order).")
@click.option("--coverage", type=float, help="Synthetic: stop once the views see this fraction of vertices.")
@click.option(
    "--score-scale",
    type=int,
    default=4,
    show_default=True,
    help="Synthetic: score candidates at 1/N of the image size.",
)
@click.option("--view-size", default=f"{WIDTH}x{HEIGHT}", show_default=True, callback=size_option,
              help="WIDTHxHEIGHT of the views (ScanNet's depth size; predict renders 320x240).")  # fmt: skip
@click.option("--threads", type=int, default=0, show_default=True, help="Ray-casting threads (0 = all).")
@click.option("--force", is_flag=True, help="Render again even if the view set is up to date.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@common_options
def command(scenes: tuple[str, ...], data_root: str | None, split: str | None, poses: str, out_root: str | None,
            frame_skip: int, intrinsics: str, shading: str, max_views: int | None, coverage: float | None,
            score_scale: int, view_size: list[int], threads: int, force: bool, as_json: bool,
            quiet: bool) -> None:  # fmt: skip
    """Render SCENE... (scene folders or mesh files) into colour, label and depth images.

    \b
    jpseg render data/scene1000_00                       # synthetic poses, greedy coverage
    jpseg render data/scene1000_00 --poses sfm           # every 20th scan frame
    jpseg render --data-root data --split val --max-views 50
    """
    if not scenes and split is None:
        raise click.UsageError("give SCENE... or --split")
    width, height = view_size
    options = RenderOptions(poses=poses, width=width, height=height, intrinsics=intrinsics,
                            frame_skip=frame_skip, shading=shading, max_views=max_views,
                            coverage=coverage, score_scale=score_scale)  # fmt: skip
    try:
        options.check()
    except InputError as exc:
        raise click.UsageError(str(exc)) from None
    refs = resolve_scenes(scenes, data_root_from(data_root), split)
    root = output_root(out_root)
    report = reporter(quiet or as_json)
    results = [render_scene(s, root, options, force, threads, report).summary() for s in refs]
    if as_json:
        print_json(results)
    elif not quiet:
        table = Table(title=f"{poses} views under {root}")
        for col in ("scene", "candidates", "valid", "views", "vertex coverage", "seconds", ""):
            table.add_column(col)
        for r in results:
            table.add_row(r["scene_id"], str(r["candidates"]), str(r["valid"]), str(r["views"]),
                          f"{100 * r['coverage']:.1f} %", f"{r['seconds']:.1f}",
                          "up to date" if r["skipped"] else "")  # fmt: skip
        console.print(table)
