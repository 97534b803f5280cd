"""Training loop of the joint point network (``jpseg train points``).

Recipe (paper section 6 / the authors' code): weighted cross entropy (weights = class weight ×
core mask × not-dropped, labels 255 ignored; the sum divided by the number of points with
non-zero weight), Adam at 1e-3, batch 6 per process, learning rate × 0.9 every 2000 steps (the
paper; ``lr_schedule="poly"`` gives the code's (1 − step/T)^0.9 decay to 0 over the run), and the
original's batch-norm momentum schedule (decay 0.5 → 0.99 by halving 1 − decay every 2000 steps).

Determinism: sample ``g`` of the run (``g = step·B·world + rank·B + b``) is cut with
``numpy.random.default_rng([seed, g])`` from the scene that a per-epoch permutation of the
training scenes assigns to it, so data never depends on what ran before; dropout draws from the
torch RNG, which checkpoints capture. A resumed run therefore reproduces the uninterrupted one.

Validation (every ``val_every`` steps and at the end) labels each whole val scene exactly as
``jpseg predict`` does (:func:`jpseg.points.window.sliding_window` with the default
``WindowSettings``, uncovered vertices filled by ``WindowScores.labels``) and scores every vertex
as ``jpseg eval`` does (:mod:`jpseg.evaluate`): the best val mIoU keeps ``best.safetensors``.

Multi-GPU / multi-node: launch with ``torchrun --nproc-per-node N -m jpseg train points ...``;
each process trains on its own slice of every step's samples under DistributedDataParallel
(NCCL on CUDA, Gloo on CPU). Every process validates its share of the val scenes (scene
``r``, ``r + N``, ...) with rank 0's BatchNorm statistics, and the confusion matrices are summed
over the processes, so no process waits in a collective while another validates; only rank 0
writes files.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from jpseg.classes import IGNORE_INDEX, index_to_nyu40
from jpseg.errors import InputError
from jpseg.evaluate import SIZE, confusion_matrix, summarize
from jpseg.io.scannet import SceneRef
from jpseg.memory import keep_freed_memory
from jpseg.points.data import (
    SceneArrays,
    class_weights,
    collate,
    label_counts,
    load_scene,
    make_sample,
)
from jpseg.points.network import JointNet, JointNetConfig
from jpseg.points.window import WindowSettings, sliding_window
from jpseg.progress import NULL, Reporter
from jpseg.train.common import (
    RunDir,
    broadcast_buffers,
    distributed,
    end_distributed,
    mean_over_ranks,
    seed_everything,
    sum_over_ranks,
)
from jpseg.train.config import PointsTrainConfig
from jpseg.train.pipeline import training_pipeline
from jpseg.train.prefetch import Prefetcher

LOG_FIELDS = ["epoch", "lr", "loss", "accuracy", "seconds", "val_miou", "val_accuracy"]
BN_DECAY_STEP = 2000


def total_steps(cfg: PointsTrainConfig, num_scenes: int, world: int = 1) -> int:
    """``steps``, or enough steps for ``epochs`` passes (one sample per scene per epoch)."""
    if cfg.steps is not None:
        return cfg.steps
    return max(1, math.ceil(cfg.epochs * num_scenes / (cfg.batch_size * world)))


def lr_factor(cfg: PointsTrainConfig, step: int, total: int) -> float:
    """Learning-rate multiplier at ``step``."""
    if cfg.lr_schedule == "step":
        return cfg.lr_decay ** (step // cfg.lr_step)
    if cfg.lr_schedule == "poly":
        return (1.0 - min(step, total) / total) ** 0.9
    raise ValueError(f"unknown lr schedule {cfg.lr_schedule!r} (step or poly)")


def bn_momentum(step: int) -> float:
    """torch BN momentum (= 1 − TF decay) of the original schedule: 0.5, 0.25, … down to 0.01."""
    return max(0.01, 0.5 * 0.5 ** (step // BN_DECAY_STEP))


class SampleStream:
    """The deterministic sample sequence of a run (see the module docstring)."""

    def __init__(self, scenes: list[SceneArrays], cfg: PointsTrainConfig, weights: np.ndarray):
        self.scenes, self.cfg, self.weights = scenes, cfg, weights
        self._perm: dict[int, np.ndarray] = {}

    def scene_of(self, g: int) -> SceneArrays:
        n = len(self.scenes)
        epoch = g // n
        if epoch not in self._perm:
            self._perm = {epoch: np.random.default_rng([self.cfg.seed, 1, epoch]).permutation(n)}
        return self.scenes[int(self._perm[epoch][g % n])]

    def sample(self, g: int):
        rng = np.random.default_rng([self.cfg.seed, 0, g])
        return make_sample(self.scene_of(g), self.cfg.network, self.cfg.sample, self.weights, rng)

    def batch(self, step: int, rank: int = 0, world: int = 1) -> list:
        b = self.cfg.batch_size
        first = (step * world + rank) * b
        return [self.sample(first + i) for i in range(b)]

    def prepared(self, model: JointNet, step: int, rank: int = 0, world: int = 1):
        """A step's batch tensors (CPU) and the network's index plan of them (what the data
        thread prepares ahead): ``(batch, plan)``."""
        batch = collate(self.batch(step, rank, world))
        return batch, model.plan(batch["xyz"], batch["scene_xyz"] if model.config.use_scene else None)


def weighted_loss(logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Σ w·CE / #(w > 0) over all points of the batch (labels 255 have weight 0)."""
    ce = F.cross_entropy(
        logits.reshape(-1, logits.shape[-1]).float(),
        labels.reshape(-1),
        ignore_index=IGNORE_INDEX,
        reduction="none",
    )
    w = weights.reshape(-1)
    return (ce * w).sum() / (w > 0).sum().clamp_min(1)


def validate(
    model: JointNet, scenes: list[SceneArrays], device: torch.device, reporter: Reporter = NULL
) -> dict[str, Any]:
    """Label every vertex of each scene as ``jpseg predict`` does and score it as ``jpseg eval``
    does (unannotated vertices do not count): :func:`jpseg.evaluate.summarize` of the confusion
    matrix summed over all processes (each passes its share of the val scenes)."""
    confusion = np.zeros((SIZE, SIZE), np.uint64)
    with reporter.task("validating", total=len(scenes)) as advance:
        for scene in scenes:
            feats = scene.point_features(np.arange(len(scene.xyz)), model.config)
            pred = sliding_window(model, scene.xyz, feats, WindowSettings(), device).labels(scene.xyz)
            annotated = scene.labels != IGNORE_INDEX
            confusion += confusion_matrix(
                index_to_nyu40(scene.labels[annotated]), index_to_nyu40(pred[annotated])
            )
            advance()
    return summarize(sum_over_ranks(confusion, device))


def _autocast(device: torch.device, bf16: bool):
    return torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=bf16)


def load_scenes(
    refs: list[SceneRef],
    net: JointNetConfig,
    out_root: Path | None,
    source: str,
    reporter: Reporter,
    what: str,
) -> list[SceneArrays]:
    out = []
    with reporter.task(f"loading {what} scenes", total=len(refs)) as advance:
        for ref in refs:
            out.append(load_scene(ref, net, out_root, source))
            advance()
    return out


def train_points(
    cfg: PointsTrainConfig,
    train_refs: list[SceneRef],
    val_refs: list[SceneRef],
    run_dir: Path,
    out_root: Path | None = None,
    device: torch.device | str = "cpu",
    resume: bool = False,
    force: bool = False,
    reporter: Reporter = NULL,
) -> dict[str, Any]:
    """Train (or, with ``resume``, continue) a run in ``run_dir``; returns the summary that is also
    written there. A folder that already holds a run needs ``resume`` or ``force`` (start over)."""
    if not train_refs:
        raise InputError("no training scenes", run_dir)
    device = torch.device(device)
    rank, world, started = distributed()
    if world > 1 and device.type == "cuda":
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    generator = seed_everything(cfg.seed + rank)
    keep_freed_memory()
    train = load_scenes(train_refs, cfg.network, out_root, cfg.source, reporter, "training")
    val = load_scenes(val_refs[rank::world], cfg.network, out_root, cfg.source, reporter, "validation")
    pipeline = training_pipeline(train_refs, val_refs, out_root, cfg.source, cfg.network.use_image_features)
    weights = class_weights(label_counts(train))
    stream = SampleStream(train, cfg, weights)
    total = total_steps(cfg, len(train), world)

    model = JointNet(cfg.network).to(device)
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_factor(cfg, s, total))
    run = RunDir(run_dir, "points", cfg.to_dict())
    state = run.start(model, optimizer, scheduler, generator, resume, force)
    train_model: torch.nn.Module = model
    if world > 1:
        train_model = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[device.index] if device.type == "cuda" else None
        )
    log = run.log(LOG_FIELDS, resume_step=state.step if resume else None) if rank == 0 else None
    training_info = {"class_weights": [float(w) for w in weights], "pipeline": pipeline}
    last_val: dict[str, float] = state.extra.get("last_val", {})
    losses: list[float] = []
    model.train()
    data = Prefetcher(lambda step: stream.prepared(model, step, rank, world), total)
    with reporter.task("training", total=total) as advance, data:
        advance(state.step)
        while state.step < total:
            t0 = time.perf_counter()
            for m in model.modules():
                if isinstance(m, torch.nn.BatchNorm1d):
                    m.momentum = bn_momentum(state.step)
            batch, plan = data.get(state.step)
            batch, plan = {k: v.to(device) for k, v in batch.items()}, plan.to(device)
            with _autocast(device, cfg.bf16):
                logits = train_model(
                    batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"], plan
                )
            loss = weighted_loss(logits, batch["labels"], batch["weights"])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
            scheduler.step()
            state.step += 1
            state.epoch = state.step * cfg.batch_size * world // len(train)
            loss_value = mean_over_ranks(loss.detach())
            run.check_loss(loss_value, state.step)
            losses.append(loss_value)
            advance(loss=loss_value)
            row: dict[str, Any] = {}
            if val_refs and (state.step % cfg.val_every == 0 or state.step == total):
                broadcast_buffers(model)  # every process validates (and rank 0 saves) rank 0's network
                last_val = validate(model, val, device)
                row = {"val_miou": last_val["miou"], "val_accuracy": last_val["accuracy"]}
                if last_val["miou"] > state.best_score:
                    state.best_score = last_val["miou"]
                    if rank == 0:
                        run.save_weights(
                            "best", model, {**training_info, "step": state.step, "val": last_val}
                        )
            if rank != 0:
                continue
            if row or state.step % cfg.log_every == 0 or state.step == total:
                keep = (batch["weights"] > 0) & (batch["labels"] != IGNORE_INDEX)
                acc = (logits.argmax(-1)[keep] == batch["labels"][keep]).float().mean()
                log.log(
                    state.step,
                    epoch=state.epoch,
                    lr=scheduler.get_last_lr()[0],
                    loss=loss_value,
                    accuracy=float(acc),
                    seconds=time.perf_counter() - t0,
                    **row,
                )
            if state.step % cfg.checkpoint_every == 0 or state.step == total:
                state.extra = {"last_val": last_val}
                run.save_resume(model, optimizer, scheduler, state, generator)
    broadcast_buffers(model)  # the final network is the same on every process
    summary: dict[str, Any] = {
        "steps": state.step,
        "epochs": state.epoch,
        "rank": rank,
        "losses_this_session": losses,
    }
    if rank == 0:
        run.save_weights("last", model, {**training_info, "step": state.step, "val": last_val})
        summary.update(
            {
                "last_loss": losses[-1] if losses else None,
                "best_val_miou": state.best_score if math.isfinite(state.best_score) else None,
                "last_val": last_val,
                "run_dir": str(run.path),
            }
        )
        run.write_summary({k: v for k, v in summary.items() if k != "losses_this_session"})
    if started:
        end_distributed()
    return summary
