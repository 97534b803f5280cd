"""``jpseg predict``: label every vertex of one or more scenes, running missing stages on the way."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import click

from jpseg.cli.common import common_options, console, data_root_option, print_json, reporter, size_option
from jpseg.errors import InputError
from jpseg.geometry import UP_AXES
from jpseg.io.layout import output_root, predictions_dir
from jpseg.io.scannet import data_root_from, resolve_scenes
from jpseg.points.window import COVER_MODES, WindowSettings
from jpseg.stages.predict import (
    PredictOptions,
    check_options,
    load_point_network,
    predict_scene,
    prediction_done,
)  # fmt: skip
from jpseg.stages.render import RenderOptions
from jpseg.train.common import choose_device
from jpseg.weights import BUNDLED_IMAGE, BUNDLED_POINTS, bundled_weights


def _shard(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    try:
        i, n = (int(x) for x in value.split("/"))
    except ValueError:
        raise click.BadParameter("use I/N, e.g. 0/4") from None
    if not 0 <= i < n:
        raise click.BadParameter(f"need 0 <= I < N, got {value}")
    return i, n


@click.command("predict")
@click.argument("paths", nargs=-1)
@data_root_option
@click.option("--split", help="Predict every scene of this split (train, val, test).")
@click.option(
    "--out", "out_root", type=click.Path(path_type=Path), help="Output root [$JPSEG_OUT, ./jpseg-out]."
)
@click.option("--weights", type=click.Path(path_type=Path), help="Point-network weights [bundled demo].")
@click.option(
    "--image-weights", type=click.Path(path_type=Path), help="Image-network weights [bundled demo]."
)
@click.option("--source", type=click.Choice(["synthetic", "sfm"]), default="synthetic", show_default=True,
              help="Views whose image features are used (rendered if missing).")  # fmt: skip
@click.option(
    "--max-views",
    type=int,
    default=40,
    show_default=True,
    help="At most this many synthetic views when rendering (the bundled weights' setting).",
)
@click.option(
    "--view-size",
    default="320x240",
    show_default=True,
    callback=size_option,
    help="WIDTHxHEIGHT of rendered views (the bundled weights' setting; the paper used 640x480).",
)
@click.option("--window", type=float, default=1.5, show_default=True, help="Window core size (m).")
@click.option("--stride", type=float, default=0.45, show_default=True, help="Window stride in x and y (m).")
@click.option(
    "--padding",
    type=float,
    default=0.5,
    show_default=True,
    help="Padding of the scene extent (m; the paper's, the authors' code used 0.75).",
)
@click.option("--scene-samples", type=int, default=1, show_default=True, help="Scene samples, each voting.")
@click.option("--cover", type=click.Choice(COVER_MODES), default="interpolate", show_default=True,
              help="interpolate: one network input per window, the other core vertices by 3-NN; "
              "chunks: every vertex through the network.")  # fmt: skip
@click.option("--batch-size", type=int, default=8, show_default=True, help="Network inputs per batch.")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--bf16", is_flag=True, help="bfloat16 point network (faster for wide networks on AMX CPUs "
              "and GPUs; labels agree with float32 on ~99.5 % of vertices).")  # fmt: skip
@click.option("--device", default="auto", show_default=True, help="cpu, cuda, cuda:N or auto.")
@click.option(
    "--up", type=click.Choice(UP_AXES), default="z", show_default=True, help="Up axis of bare meshes."
)
@click.option("--scale", type=float, default=1.0, show_default=True, help="Multiply coordinates (to metres).")
@click.option("--save-scores", is_flag=True, help="Also write per-vertex class probabilities (float16 .npy).")
@click.option("--continue", "resume", is_flag=True, help="Skip scenes whose predictions exist.")
@click.option("--shard", help="Take scenes I, I+N, I+2N, ... (I/N, 0-based) to spread a split over jobs.")
@click.option("--force", is_flag=True, help="Redo every stage, even finished ones.")
@click.option("--json", "as_json", is_flag=True, help="Print the per-scene summaries as JSON on stdout.")
@common_options
def command(paths: tuple[str, ...], data_root: Path | None, split: str | None, out_root: Path | None,
            weights: Path | None, image_weights: Path | None, source: str, max_views: int, view_size: list[int], window: float,
            stride: float, padding: float, scene_samples: int, cover: str, batch_size: int, seed: int, bf16: bool, device: str, up: str,
            scale: float, save_scores: bool, resume: bool, shard: str | None, force: bool, as_json: bool,
            quiet: bool) -> None:  # fmt: skip
    """Label every vertex of the scenes in PATHS (mesh files, scene folders, globs) and/or --split.

    \b
    jpseg predict scene.ply                       # a bare mesh: metres, z up
    jpseg predict scans/scene0011_00              # a ScanNet scene folder
    jpseg predict --data-root scannet --split val --continue
    for s in scans/*/; do jpseg predict "$s" --continue; done

    Writes <out>/predictions/<id>.txt (one nyu40 id per vertex, the ScanNet benchmark format),
    <id>_labels.ply and <id>.json. Missing earlier stages (synthetic-view render, back-projection)
    run first and are kept under <out>/<id>/.
    """
    if not paths and split is None:
        raise click.UsageError("give scenes (PATHS) or --split")
    if min(window, stride) <= 0 or padding < 0 or scene_samples < 1 or batch_size < 1:
        raise click.UsageError("--window and --stride must be positive, --padding >= 0, counts >= 1")
    shard_of = _shard(shard)
    width, height = view_size
    root = output_root(out_root)
    check_options(
        PredictOptions(Path(), None, source=source, up=up, scale=scale,
                       render=replace(RenderOptions(), max_views=max_views, width=width, height=height))
    )  # fmt: skip
    scenes = resolve_scenes(paths, data_root_from(data_root), split)
    if shard_of is not None:
        scenes = scenes[shard_of[0] :: shard_of[1]]
    rep = reporter(quiet or as_json)
    dev = choose_device(device)
    weights = weights or bundled_weights(BUNDLED_POINTS)
    net = load_point_network(weights, dev)
    if net.config.use_image_features:
        image_weights = image_weights or bundled_weights(BUNDLED_IMAGE)
    options = PredictOptions(
        weights=weights, image_weights=image_weights, source=source,
        windows=WindowSettings(window=window, stride=stride, padding=padding, scene_samples=scene_samples,
                               batch_size=batch_size, cover=cover, seed=seed, bf16=bf16),
        render=replace(RenderOptions(), max_views=max_views, width=width, height=height), up=up, scale=scale, save_scores=save_scores,
        device=str(dev), force=force,
    )  # fmt: skip
    summaries, failed = [], []
    with rep.task("scenes", total=len(scenes)) as advance:
        for scene in scenes:
            if resume and not force and prediction_done(root, scene.id):
                summaries.append({"scene_id": scene.id, "skipped": True})
                advance()
                continue
            try:
                summary = predict_scene(scene, root, options, net, rep)
            except InputError as exc:
                if len(scenes) == 1:
                    raise
                rep.warn(f"skipped {scene.id}: {exc}")
                failed.append(scene.id)
                advance()
                continue
            summaries.append(summary)
            rep.info(f"{scene.id}: {summary['num_vertices']} vertices, {summary['windows']} windows, "
                     f"{summary['uncovered_vertices']} uncovered, {sum(summary['timings'].values()):.1f} s")  # fmt: skip
            advance()
    if as_json:
        print_json({"predictions": str(predictions_dir(root)), "scenes": summaries, "failed": failed})
    elif not quiet:
        console.print(f"wrote predictions of {len(summaries)} scenes to {predictions_dir(root)}")
    if failed:
        raise InputError(f"{len(failed)} of {len(scenes)} scenes failed: {', '.join(failed)}")
