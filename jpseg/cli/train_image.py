"""``jpseg train image``: train the 2D segmentation network on rendered views."""

from __future__ import annotations

import math
from pathlib import Path

import click

from jpseg.cli.common import (
    SEED,
    Finite,
    common_options,
    console,
    field_default,
    field_option,
    print_json,
    reporter,
    size_option,
    training_scenes,
)
from jpseg.image.config import ENCODERS, NetworkConfig
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.io.scannet import data_root_from, resolve_scenes
from jpseg.train.config import DEFAULT_LR, OPTIMIZERS, ImageTrainConfig

C = ImageTrainConfig


@click.command("image")
@training_scenes("Validate on this split of --data-root [val, when no --val is given].")
@click.option(
    "--out",
    "out_root",
    type=click.Path(path_type=Path),
    help="Output root holding the rendered views [$JPSEG_OUT].",
)
@click.option(
    "--run",
    "run_dir",
    type=click.Path(path_type=Path),
    help="Run folder: checkpoints, weights, log [OUT/runs/image-ENCODER].",
)
@click.option(
    "--source",
    "sources",
    type=click.Choice(POSE_SOURCES),
    multiple=True,
    help="View sets to train on; repeatable [synthetic].",
)
@field_option(
    NetworkConfig,
    "encoder",
    "--encoder",
    type=click.Choice(ENCODERS),
    help="small: CPU default; large: ResNet-34-style, for GPUs.",
)
@click.option(
    "--image-size",
    default="x".join(map(str, field_default(C, "image_size"))),
    show_default=True,
    callback=size_option,
    help="Network input WIDTHxHEIGHT; views are resized to it (backproject uses it too).",
)
@field_option(C, "batch_size", "--batch-size", type=int)
@field_option(C, "epochs", "--epochs", type=int)
@field_option(C, "optimizer", "--optimizer", type=click.Choice(OPTIMIZERS))
@click.option(
    "--lr",
    type=Finite(min=0, min_open=True),
    help="Base learning rate [" + ", ".join(f"{k} {v:g}" for k, v in DEFAULT_LR.items()) + "].",
)
@field_option(C, "weight_decay", "--weight-decay", type=Finite(min=0))
@click.option("--class-weighted", is_flag=True, help="Weight the loss by 1/ln(1.2 + class pixel share).")
@field_option(
    C, "scale", "--scale", nargs=2, type=float, help="Random scale range of the augmentation (1 1: none)."
)
@click.option("--no-flip", is_flag=True, help="No random horizontal flips.")
@field_option(
    C,
    "jitter",
    "--jitter",
    type=Finite(0, 1),
    help="Colour jitter amount (brightness, contrast, saturation).",
)
@field_option(
    C,
    "photometric",
    "--photometric",
    type=Finite(0, 2),
    help="Strength of the camera-like augmentation: exposure, white balance, saturation, blur, "
    "sensor noise and JPEG re-encoding (0: off).",
)
@field_option(
    C, "val_stride", "--val-stride", type=int, help="Validate on every N-th view of each val scene."
)
@click.option("--init", type=click.Path(path_type=Path), help="Start from these image weights.")
@field_option(C, "seed", "--seed", type=SEED)
@click.option("--device", default="auto", show_default=True, help="auto, cpu, cuda or cuda:N.")
@click.option("--bf16", is_flag=True, help="bfloat16 autocast (fast on AMX CPUs and recent GPUs).")
@click.option(
    "--threads",
    type=click.IntRange(0),
    default=0,
    show_default=True,
    help="torch CPU threads (0 = torch's default).",
)
@click.option("--resume", is_flag=True, help="Continue the run in the run folder.")
@click.option("--force", is_flag=True, help="Start over even if the run folder holds a run.")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as JSON on stdout.")
@common_options
def command(
    scenes: tuple[str, ...],
    split: str | None,
    val_paths: tuple[str, ...],
    val_split: str | None,
    data_root: Path | None,
    out_root: Path | None,
    run_dir: Path | None,
    sources: tuple[str, ...],
    encoder: str,
    image_size: list[int],
    batch_size: int,
    epochs: int,
    optimizer: str,
    lr: float | None,
    weight_decay: float,
    class_weighted: bool,
    scale: tuple[float, float],
    no_flip: bool,
    jitter: float,
    photometric: float,
    val_stride: int,
    init: Path | None,
    seed: int,
    device: str,
    bf16: bool,
    threads: int,
    resume: bool,
    force: bool,
    as_json: bool,
    quiet: bool,
) -> None:
    """Train the 2D network on the rendered colour + label views of SCENES (or a --split).

    \b
    jpseg render --data-root synth --split train && jpseg render --data-root synth --split val
    jpseg train image --data-root synth --epochs 20 --image-size 160x120
    jpseg train image --data-root synth --resume            # continue after an interruption

    Each epoch ends with the 2D val mIoU; the run keeps best.safetensors and last.safetensors.
    On a 2-core CPU (small encoder, batch 8) a step takes about 0.19 s at 160x120 and 0.61 s at
    320x240; --bf16 does not pay there.
    """
    cfg = ImageTrainConfig(
        network=NetworkConfig.preset(encoder).to_dict(),
        image_size=image_size,
        sources=list(sources or ("synthetic",)),
        batch_size=batch_size,
        epochs=epochs,
        optimizer=optimizer,
        lr=lr if lr is not None else DEFAULT_LR.get(optimizer, DEFAULT_LR["adam"]),
        weight_decay=weight_decay,
        class_weighted=class_weighted,
        scale=list(scale),
        flip=not no_flip,
        jitter=jitter,
        photometric=photometric,
        val_stride=val_stride,
        bf16=bf16,
        seed=seed,
        init=str(init) if init else None,
    )
    cfg.check()
    import torch

    from jpseg.train.common import choose_device
    from jpseg.train.image import train_image

    if threads:
        torch.set_num_threads(threads)
    root = data_root_from(data_root)
    train_refs = resolve_scenes(scenes, root, split or (None if scenes else "train"))
    val_refs = resolve_scenes(val_paths, root, val_split or (None if val_paths or scenes else "val"))
    out = output_root(out_root)
    run = run_dir or out / "runs" / f"image-{encoder}"
    result = train_image(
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
    if as_json:
        print_json(result)
    elif not quiet:
        best = result.get("best_val_miou")
        base = (result.get("majority_baseline") or {}).get("miou")
        console.print(
            f"trained {result['steps']} steps on {result['train_views']} views; last loss "
            f"{result.get('last_loss') or float('nan'):.4f}"
            + (f"; best val mIoU {best:.4f}" if best is not None else "")
            + (f" (majority-class baseline {base:.4f})" if base is not None and not math.isnan(base) else "")
            + f"; weights in {result['run_dir']}"
        )
