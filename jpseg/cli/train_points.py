"""``jpseg train points``: train the joint point network."""

from __future__ import annotations

from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import (
    SEED,
    Finite,
    common_options,
    console,
    field_default,
    field_option,
    print_json,
    reporter,
    training_scenes,
)
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.io.scannet import data_root_from, resolve_scenes
from jpseg.points.config import ABLATIONS, PRESETS, SampleConfig, preset
from jpseg.train.config import PointsTrainConfig

C = PointsTrainConfig


@click.command("points")
@training_scenes("Validate on this split of --data-root (e.g. val).")
@click.option(
    "--out",
    "out_root",
    type=click.Path(path_type=Path),
    help="Output root holding backproject's features [$JPSEG_OUT].",
)
@click.option(
    "--run",
    "run_dir",
    type=click.Path(path_type=Path),
    help="Run folder: checkpoints, weights, log [OUT/runs/points-PRESET].",
)
@click.option("--preset", "preset_name", type=click.Choice(list(PRESETS)), default="paper", show_default=True)
@click.option(
    "--ablation",
    type=click.Choice(list(ABLATIONS)),
    default="full",
    show_default=True,
    help="Table 3 inputs: xyz (PointNet++), xyz+gc (+scene encoder), normal (xyz+n), global (xyz+n+gc), "
    "xyz+n+d (+image features, no scene encoder), full (all).",
)
@field_option(
    C,
    "source",
    "--source",
    type=click.Choice(POSE_SOURCES),
    help="Which view set's back-projected features to read.",
)
@field_option(C, "batch_size", "--batch-size", type=click.IntRange(1), help="Samples per step (per process).")
@field_option(C, "lr", "--lr", type=Finite(min=0, min_open=True))
@field_option(
    C,
    "lr_schedule",
    "--lr-schedule",
    type=click.Choice(["step", "poly"]),
    help="step: x0.9 every 2000 steps (paper); poly: (1-t/T)^0.9 (authors' code).",
)
@click.option(
    "--feature-dropout",
    type=Finite(0, 1),
    default=0.0,
    show_default=True,
    help="Share of training samples whose image features are zeroed, so that the network also "
    "learns to label from geometry alone.",
)
@click.option("--steps", type=click.IntRange(1), help="Training steps.")
@click.option(
    "--epochs",
    type=click.IntRange(1),
    help=f"Epochs (one sample per training scene each) [{field_default(C, 'epochs')}].",
)
@field_option(C, "seed", "--seed", type=SEED)
@field_option(C, "val_every", "--val-every", type=click.IntRange(1), help="Steps between validations.")
@field_option(C, "log_every", "--log-every", type=click.IntRange(1))
@field_option(C, "checkpoint_every", "--checkpoint-every", type=click.IntRange(1))
@click.option("--device", default="auto", show_default=True, help="auto, cpu, cuda or cuda:N.")
@click.option(
    "--bf16",
    is_flag=True,
    help="bfloat16 autocast (AMX CPUs, GPUs): on a 2-core CPU 1.5x faster for paper, 1.3x for "
    "lite; the loss runs a few % above float32's.",
)
@click.option("--resume", is_flag=True, help="Continue the run in the run folder.")
@click.option("--force", is_flag=True, help="Start over even if the run folder holds a run.")
@click.option("--summary", is_flag=True, help="Print the presets' parameter counts and FLOPs, then exit.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@common_options
def command(
    scenes: tuple[str, ...],
    split: str | None,
    val_paths: tuple[str, ...],
    val_split: str | None,
    data_root: Path | None,
    out_root: Path | None,
    run_dir: Path | None,
    preset_name: str,
    ablation: str,
    source: str,
    batch_size: int,
    lr: float,
    lr_schedule: str,
    feature_dropout: float,
    steps: int | None,
    epochs: int | None,
    seed: int,
    val_every: int,
    log_every: int,
    checkpoint_every: int,
    device: str,
    bf16: bool,
    resume: bool,
    force: bool,
    summary: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Train the joint point network on labelled scenes (folders, meshes, or a --split).

    \b
    jpseg train points --summary
    jpseg train points --data-root synth/ --val-split val --preset lite --ablation global --steps 2000
    torchrun --nproc-per-node 4 -m jpseg train points --split train --val-split val   # DDP

    Image features (--ablation full) come from `jpseg backproject` under --out.
    On a 2-core CPU (batch 6, 2 threads) a step takes about 0.6 s with --preset lite (0.55 s
    with --bf16) and 5.3 s with paper (3.5 s with --bf16: it pays for paper).
    """
    if summary:
        _print_summary(ablation, as_json)
        return
    from jpseg.train.common import choose_device
    from jpseg.train.points import train_points

    if steps is not None and epochs is not None:
        raise click.UsageError("give --steps or --epochs, not both")
    root = data_root_from(data_root)
    train_refs = resolve_scenes(scenes, root, split or (None if scenes else "train"))
    val_refs = resolve_scenes(val_paths, root, val_split) if (val_paths or val_split) else []
    out = output_root(out_root)
    cfg = PointsTrainConfig(
        network=preset(preset_name, ablation),
        sample=SampleConfig(feature_dropout=feature_dropout),
        batch_size=batch_size,
        lr=lr,
        lr_schedule=lr_schedule,
        steps=steps,
        epochs=epochs or field_default(C, "epochs"),
        seed=seed,
        source=source,
        val_every=val_every,
        log_every=log_every,
        checkpoint_every=checkpoint_every,
        bf16=bf16,
    )
    run = run_dir or out / "runs" / f"points-{preset_name}"
    result = train_points(
        cfg,
        train_refs,
        val_refs,
        run,
        out,
        choose_device(device),
        resume=resume,
        force=force,
        reporter=reporter(quiet or as_json),
    )
    if result.get("rank", 0) != 0:
        return
    if as_json:
        print_json({k: v for k, v in result.items() if k != "losses_this_session"})
    elif not quiet:
        best = result.get("best_val_miou")
        console.print(
            f"trained {result['steps']} steps; last loss {result.get('last_loss') or float('nan'):.4f}"
            + (f"; best val mIoU {best:.4f}" if best is not None else "")
            + f"; weights in {result['run_dir']}"
        )


def _print_summary(ablation: str, as_json: bool) -> None:
    from jpseg.points.network import JointNet, flop_count, parameter_counts

    rows = []
    for name in PRESETS:
        cfg = preset(name, ablation)
        counts = parameter_counts(JointNet(cfg))
        rows.append(
            {
                "preset": name,
                "ablation": ablation,
                **counts,
                "gflop_per_window": flop_count(cfg) / 1e9,
                "points": cfg.num_points,
                "scene_points": cfg.scene_points,
            }
        )
    if as_json:
        print_json(rows)
        return
    table = Table(title=f"joint network presets (ablation {ablation})")
    for col in ("preset", "local enc.", "scene enc.", "decoder", "head", "total", "GFLOP"):
        table.add_column(col, justify="right" if col != "preset" else "left")
    for r in rows:
        table.add_row(
            r["preset"],
            *(f"{r[k]:,}" for k in ("local_encoder", "scene_encoder", "decoder", "head", "total")),
            f"{r['gflop_per_window']:.2f}",
        )
    console.print(table)
