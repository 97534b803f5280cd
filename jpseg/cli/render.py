"""``jpseg render``: views of scenes from scan (SfM) or synthetic poses."""

from __future__ import annotations

from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import (
    common_options,
    console,
    data_root_option,
    field_default,
    field_option,
    for_each_scene,
    print_json,
    raise_failed,
    reporter,
    scene_id_option,
    select_scenes,
    shard_option,
    size_option,
)
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.render.options import SHADINGS, RenderOptions

R = RenderOptions


@click.command("render")
@click.argument("scenes", nargs=-1)
@data_root_option
@click.option("--split", help="Render every scene of this split of --data-root (train, val, test).")
@scene_id_option
@field_option(
    R,
    "poses",
    "--source",
    "--poses",
    "poses",
    type=click.Choice(POSE_SOURCES),
    help="Scan poses (.sens or pose/) or the paper's 2700 synthetic candidates + greedy coverage.",
)
@click.option(
    "--out", "out_root", type=click.Path(path_type=Path), help="Output root [$JPSEG_OUT, ./jpseg-out]."
)
@field_option(R, "frame_skip", "--frame-skip", type=int, help="SfM: use every N-th frame.")
@field_option(
    R,
    "intrinsics",
    "--intrinsics",
    type=click.Choice(["depth", "color"]),
    help="Which scan camera's intrinsics to use (rescaled to the image size): from the .sens, else "
    "intrinsic/intrinsic_<camera>.txt or the scene folder's intrinsic_<camera>.txt, else <scene>.txt.",
)
@field_option(
    R,
    "shading",
    "--shading",
    type=click.Choice(SHADINGS),
    help="smooth: barycentric vertex colours; flat: mean face colour (the reference renderer).",
)
@field_option(R, "max_views", "--max-views", type=int, help="Synthetic: keep at most N views (greedy order).")
@field_option(
    R,
    "coverage",
    "--coverage",
    type=float,
    help="Synthetic: stop once the views see this fraction of vertices.",
)
@field_option(
    R, "score_scale", "--score-scale", type=int, help="Synthetic: score candidates at 1/N of the image size."
)
@click.option(
    "--view-size",
    default=f"{field_default(R, 'width')}x{field_default(R, 'height')}",
    show_default=True,
    callback=size_option,
    help="WIDTHxHEIGHT of the views (the paper's; predict renders what its weights record).",
)
@field_option(R, "jpeg_quality", "--jpeg-quality", type=int, help="JPEG quality of the colour images.")
@field_option(R, "threads", "--threads", type=int, help="Ray-casting threads (0 = all).")
@shard_option
@click.option("--force", is_flag=True, help="Render again even if the view set is up to date.")
@click.option("--json", "as_json", is_flag=True, help="Print a JSON summary on stdout.")
@common_options
def command(
    scenes: tuple[str, ...],
    data_root: str | None,
    split: str | None,
    scene_id: str | None,
    poses: str,
    out_root: str | None,
    frame_skip: int,
    intrinsics: str,
    shading: str,
    max_views: int | None,
    coverage: float | None,
    score_scale: int,
    view_size: list[int],
    jpeg_quality: int,
    threads: int,
    shard: tuple[int, int] | None,
    force: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Render SCENE... (scene folders or mesh files) into colour, label and depth images.

    \b
    jpseg render data/scans/scene1000_00                  # synthetic poses, greedy coverage
    jpseg render data/scans/scene1000_00 --source sfm     # every 20th scan frame
    jpseg render --data-root data --split val --max-views 50
    """
    width, height = view_size
    options = RenderOptions(
        poses=poses,
        width=width,
        height=height,
        intrinsics=intrinsics,
        frame_skip=frame_skip,
        shading=shading,
        max_views=max_views,
        coverage=coverage,
        score_scale=score_scale,
        jpeg_quality=jpeg_quality,
        threads=threads,
    )
    options.check()
    refs = select_scenes(scenes, data_root, split, scene_id, shard)
    from jpseg.stages import render
    from jpseg.stages.common import claim_scene

    root = output_root(out_root)
    rep = reporter(quiet or as_json)

    def work(scene) -> dict:
        claim_scene(root, scene, force, rep)
        return render.run(scene, root, options, force, rep).summary()

    results, failed = for_each_scene(refs, work, rep)
    if as_json:
        print_json(results)
    elif not quiet:
        table = Table(title=f"{poses} views under {root}")
        for col in ("scene", "candidates", "valid", "views", "vertex coverage", "seconds", ""):
            table.add_column(col)
        for r in results:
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
    raise_failed(failed, len(refs))
