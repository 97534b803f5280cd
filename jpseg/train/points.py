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
from jpseg.device import resolve_device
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
from jpseg.points.network import JointNet, JointNetConfig, load_point_network
from jpseg.points.window import WindowSettings, sliding_window
from jpseg.progress import NULL, Reporter
from jpseg.provenance import training_pipeline
from jpseg.train.common import (
    RunDir,
    TrainingLoop,
    broadcast_buffers,
    distributed,
    end_distributed,
    mean_over_ranks,
    seed_everything,
    sum_over_ranks,
)
from jpseg.train.config import PointsTrainConfig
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
    cfg.check()
    if not train_refs:
        raise InputError("no training scenes", run_dir)
    device = resolve_device(device)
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
    if cfg.init:
        _start_from(model, cfg.init)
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
    data = Prefetcher(lambda step: stream.prepared(model, step, rank, world), total)
    loop = PointsLoop(
        run,
        model,
        optimizer,
        scheduler,
        generator,
        state,
        total,
        log,
        reporter,
        rank,
        cfg=cfg,
        train_model=train_model,
        data=data,
        val=val,
        validating=bool(val_refs),
        device=device,
        samples_per_epoch=len(train),
        world=world,
        info=training_info,
    )
    model.train()
    with data:
        loop.run()
    losses, last_val = loop.losses, loop.last_val
    broadcast_buffers(model)  # the final network is the same on every process
    summary: dict[str, Any] = {
        "steps": state.step,
        "epochs": state.epoch,
        "rank": rank,
        "losses_this_session": losses,
    }
    if rank == 0:
        run.save_weights("last", model, loop.training(last_val))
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


def _start_from(model: JointNet, path: str) -> None:
    """Load the weights at ``path`` into ``model``; they must describe the same network."""
    start, _ = load_point_network(path)
    if start.config != model.config:
        raise InputError(
            f"these weights are of another network ({_shape(start.config)}) than this run's "
            f"({_shape(model.config)})",
            path,
        )
    model.load_state_dict(start.state_dict())


def _shape(config: JointNetConfig) -> str:
    scene = "on" if config.use_scene else "off"
    return f"preset {config.preset}, {config.in_channels} input channels, scene encoder {scene}"


class PointsLoop(TrainingLoop):
    """The joint network's steps (each process its slice of the batch; the data thread prepares the
    next); validation every ``val_every`` steps and at the end, on every process."""

    def __init__(
        self,
        *loop: Any,
        cfg: PointsTrainConfig,
        train_model: torch.nn.Module,
        data: Prefetcher,
        val: list[SceneArrays],
        validating: bool,
        device: torch.device,
        samples_per_epoch: int,
        world: int,
        info: dict[str, Any],
    ) -> None:
        super().__init__(*loop)
        self.cfg, self.train_model, self.data, self.val, self.validating = (
            cfg,
            train_model,
            data,
            val,
            validating,
        )
        self.device, self.samples_per_epoch, self.world, self.info = device, samples_per_epoch, world, info
        self.last_val: dict[str, float] = self.state.extra.get("last_val", {})

    def step(self, step: int) -> float:
        self._t0 = time.perf_counter()
        for m in self.model.modules():
            if isinstance(m, torch.nn.BatchNorm1d):
                m.momentum = bn_momentum(step)
        batch, plan = self.data.get(step)
        batch, plan = {k: v.to(self.device) for k, v in batch.items()}, plan.to(self.device)
        with _autocast(self.device, self.cfg.bf16):
            logits = self.train_model(
                batch["xyz"], batch["feats"], batch["scene_xyz"], batch["scene_feats"], plan
            )
        loss = weighted_loss(logits, batch["labels"], batch["weights"])
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.scheduler.step()
        self.state.epoch = (step + 1) * self.cfg.batch_size * self.world // self.samples_per_epoch
        self._batch, self._logits = batch, logits
        return mean_over_ranks(loss.detach())

    def validate_at(self, step: int) -> bool:
        return self.validating and (step % self.cfg.val_every == 0 or step == self.total)

    def validate(self) -> dict[str, Any]:
        broadcast_buffers(self.model)  # every process validates (and rank 0 saves) rank 0's network
        self.last_val = validate(self.model, self.val, self.device)
        return self.last_val

    def log_at(self, step: int) -> bool:
        return step % self.cfg.log_every == 0 or step == self.total

    def log_fields(self) -> dict[str, Any]:
        batch = self._batch
        keep = (batch["weights"] > 0) & (batch["labels"] != IGNORE_INDEX)
        accuracy = (self._logits.argmax(-1)[keep] == batch["labels"][keep]).float().mean()
        return {
            "epoch": self.state.epoch,
            "lr": self.scheduler.get_last_lr()[0],
            "loss": self.losses[-1],
            "accuracy": float(accuracy),
            "seconds": time.perf_counter() - self._t0,
        }

    def checkpoint_at(self, step: int) -> bool:
        return step % self.cfg.checkpoint_every == 0 or step == self.total

    def extra(self) -> dict[str, Any]:
        return {"last_val": self.last_val}

    def training(self, val: dict[str, Any] | None) -> dict[str, Any]:
        return {**self.info, "step": self.state.step, "val": val if val is not None else self.last_val}
