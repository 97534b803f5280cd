"""``jpseg predict``: label every vertex of one or more scenes, running missing stages on the way."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import click

from jpseg.cli.common import (
    SEED,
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
    size_option,
)
from jpseg.io.layout import POSE_SOURCES, output_root, predictions_dir
from jpseg.points.settings import COVER_MODES, WindowSettings
from jpseg.stages.options import UP_AXES, PredictOptions

W, P = WindowSettings, PredictOptions
FROM_WEIGHTS = "[default: what the point weights record]"


@click.command("predict")
@click.argument("paths", nargs=-1)
@data_root_option
@click.option("--split", help="Predict every scene of this split (train, val, test).")
@scene_id_option
@click.option(
    "--out", "out_root", type=click.Path(path_type=Path), help="Output root [$JPSEG_OUT, ./jpseg-out]."
)
@click.option("--weights", type=click.Path(path_type=Path), help="Point-network weights [bundled demo].")
@click.option(
    "--image-weights",
    type=click.Path(path_type=Path),
    help=f"Image-network weights {FROM_WEIGHTS} (the bundled demo file when it is the recorded one).",
)
@click.option(
    "--source", type=click.Choice(POSE_SOURCES), help=f"Views whose image features are used {FROM_WEIGHTS}."
)
@click.option("--max-views", type=int, help=f"At most this many synthetic views {FROM_WEIGHTS}.")
@click.option(
    "--view-size",
    callback=lambda c, p, v: None if v is None else size_option(c, p, v),
    help=f"WIDTHxHEIGHT of rendered views {FROM_WEIGHTS}; the paper used 640x480.",
)
@field_option(W, "window", "--window", type=float, help="Window core size (m).")
@field_option(W, "stride", "--stride", type=float, help="Window stride in x and y (m).")
@field_option(
    W,
    "padding",
    "--padding",
    type=float,
    help="Padding of the scene extent (m; the paper's, the authors' code used 0.75).",
)
@field_option(
    W,
    "scene_samples",
    "--scene-samples",
    type=int,
    help="Passes over every window, each voting, each window with a fresh scene sample.",
)
@field_option(
    W,
    "cover",
    "--cover",
    type=click.Choice(COVER_MODES),
    help="interpolate: one network input per window, the other core vertices by 3-NN; "
    "chunks: every vertex through the network.",
)
@field_option(W, "batch_size", "--batch-size", type=int, help="Network inputs per batch.")
@field_option(W, "seed", "--seed", type=SEED)
@click.option(
    "--bf16",
    is_flag=True,
    help="bfloat16 point network (faster for wide networks on AMX CPUs "
    "and GPUs; labels agree with float32 on ~99.5 % of vertices).",
)
@click.option("--device", default="auto", show_default=True, help="cpu, cuda, cuda:N or auto.")
@field_option(P, "up", "--up", type=click.Choice(UP_AXES), help="Up axis of bare meshes.")
@field_option(P, "scale", "--scale", type=float, help="Multiply coordinates (to metres).")
@field_option(
    P,
    "max_windows",
    "--max-windows",
    type=int,
    help="Refuse scenes that need more windows (a mesh in millimetres without --scale).",
)
@click.option("--save-scores", is_flag=True, help="Also write per-vertex class probabilities (float16 .npy).")
@click.option(
    "--allow-mismatch",
    is_flag=True,
    help="Run even when image weights, pose source or view settings differ from those the point weights record.",
)
@click.option(
    "--continue",
    "resume",
    is_flag=True,
    help="Keep finished predictions whose inputs and settings are unchanged.",
)
@shard_option
@click.option("--force", is_flag=True, help="Redo every stage, even finished ones.")
@click.option("--json", "as_json", is_flag=True, help="Print the per-scene summaries as JSON on stdout.")
@common_options
def command(
    paths: tuple[str, ...],
    data_root: Path | None,
    split: str | None,
    scene_id: str | None,
    out_root: Path | None,
    weights: Path | None,
    image_weights: Path | None,
    source: str | None,
    max_views: int | None,
    view_size: list[int] | None,
    window: float,
    stride: float,
    padding: float,
    scene_samples: int,
    cover: str,
    batch_size: int,
    seed: int,
    bf16: bool,
    device: str,
    up: str,
    scale: float,
    max_windows: int,
    save_scores: bool,
    allow_mismatch: bool,
    resume: bool,
    shard: tuple[int, int] | None,
    force: bool,
    as_json: bool,
    quiet: bool,
) -> None:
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
    options = PredictOptions(
        weights=weights,
        image_weights=image_weights,
        source=source,
        max_views=max_views,
        view_size=tuple(view_size) if view_size else None,
        windows=WindowSettings(
            window=window,
            stride=stride,
            padding=padding,
            scene_samples=scene_samples,
            batch_size=batch_size,
            cover=cover,
            seed=seed,
            bf16=bf16,
        ),
        up=up,
        scale=scale,
        max_windows=max_windows,
        save_scores=save_scores,
        allow_mismatch=allow_mismatch,
        resume=resume,
    )
    options.check()
    scenes = select_scenes(paths, data_root, split, scene_id, shard)
    from jpseg.stages import predict
    from jpseg.train.common import choose_device

    options = replace(options, device=str(choose_device(device)))
    root = output_root(out_root)
    rep = reporter(quiet or as_json)

    def describe(s: dict) -> str:
        return (
            f"{s['scene_id']}: {s['num_vertices']} vertices, {s['windows']} windows, "
            f"{s['uncovered_vertices']} uncovered, {sum(s['timings'].values()):.1f} s"
        )

    summaries, failed = for_each_scene(
        scenes, lambda s: predict.run(s, root, options, force, rep).stats, rep, describe
    )
    if as_json:
        print_json({"predictions": str(predictions_dir(root)), "scenes": summaries, "failed": failed})
    elif not quiet:
        console.print(f"wrote predictions of {len(summaries)} scenes to {predictions_dir(root)}")
    raise_failed(failed, len(scenes))
