"""Training loop of the 2D network (``jpseg train image``).

Data: the rendered colour + label images of the training scenes' view sets (any pose sources),
held in memory at ``image_size``; validation on every ``val_stride``-th view of the val scenes
(the original's 2D validation used every 5th). Loss: cross entropy with 255 ignored, optionally
class-weighted (PointNet++'s ``1 / ln(1.2 + f_c)`` of the training pixel shares); logits are
upsampled bilinearly to the label size first, as DeepLab does. Adam or SGD (momentum 0.9) with a
polynomial decay ``(1 − step/T)^0.9`` to 0 (the original's schedule).

Determinism: step ``s`` takes its views from a per-epoch permutation drawn with
``default_rng([seed, epoch])`` and augments sample ``b`` with ``default_rng([seed, s, b])``, so
the data never depends on what ran before; dropout draws from the torch RNG, which checkpoints
capture. ``resume`` therefore continues exactly where the last checkpoint stopped.

2D val mIoU counts pixels exactly as the 3D benchmark counts vertices (``jpseg.evaluate``).
After each epoch the run keeps ``last.safetensors`` and, when val mIoU improved,
``best.safetensors``.
"""

from __future__ import annotations

import math
import time
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F

from jpseg.classes import IGNORE_INDEX, index_to_nyu40
from jpseg.device import resolve_device
from jpseg.errors import InputError
from jpseg.evaluate import confusion_matrix, summarize
from jpseg.image.data import Augment, ImageSet
from jpseg.image.network import DeepLab, build_network
from jpseg.io.layout import views_dir
from jpseg.io.scannet import SceneRef
from jpseg.memory import keep_freed_memory
from jpseg.points.data import class_weights
from jpseg.progress import NULL, Reporter
from jpseg.render.views import read_view_set
from jpseg.train.common import RunDir, TrainingLoop, seed_everything
from jpseg.train.config import ImageTrainConfig
from jpseg.weights import load_weights

LOG_FIELDS = ["epoch", "lr", "loss", "images_per_s", "val_miou", "val_accuracy"]


def labelled_views(
    scenes: list[SceneRef], root: Path, sources: list[str], stride: int = 1, reporter: Reporter = NULL
) -> list[tuple[Path, Path]]:
    """(colour, label) paths of every ``stride``-th view of the scenes' labelled view sets.

    Scenes without any such view set are skipped with a warning; none at all is an error."""
    pairs: list[tuple[Path, Path]] = []
    missing = []
    for scene in scenes:
        found = False
        for source in sources:
            folder = views_dir(root, scene.id, source)
            if not (folder / "views.json").is_file():
                continue
            views = read_view_set(folder)
            if not views.has_labels:
                continue
            found = True
            pairs.extend((views.color_path(n), views.label_path(n)) for n in views.names[::stride])
        if not found:
            missing.append(scene.id)
    if missing and len(missing) == len(scenes):
        raise InputError(
            f"no labelled {'/'.join(sources)} view sets for these scenes: run `jpseg render` first", root
        )
    if missing:
        reporter.warn(
            f"{len(missing)} scene(s) have no labelled view set and are skipped: "
            f"{', '.join(missing[:5])}{' ...' if len(missing) > 5 else ''}"
        )
    return pairs


def segmentation_loss(
    logits: torch.Tensor, labels: torch.Tensor, weights: torch.Tensor | None
) -> torch.Tensor:
    """Cross entropy of 1/4-resolution logits upsampled to the labels' size; 255 ignored; with
    class weights the sum is divided by the summed weights of the counted pixels."""
    return F.cross_entropy(
        upsample(logits.float(), labels.shape[1:]), labels, weight=weights, ignore_index=IGNORE_INDEX
    )


def upsample(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Bilinear upsampling of (B, C, h, w) to ``size`` as ``F.interpolate(..., align_corners=False)``,
    as two matrix products ``Ay @ x @ Axᵀ`` (equal to float rounding; with its backward, about twice
    as fast on the CPU)."""
    height, width = size
    ay, ax = _bilinear_matrix(height, x.shape[2], x.device), _bilinear_matrix(width, x.shape[3], x.device)
    return ay @ x @ ax.t()


@lru_cache(maxsize=16)
def _bilinear_matrix(out_size: int, in_size: int, device: torch.device) -> torch.Tensor:
    """(out_size, in_size) weights of bilinear upsampling along one axis (torch's own rule: the
    interpolation of an identity). Made outside inference mode, so that a matrix first cached by
    the 2D validation can still enter training's autograd."""
    with torch.inference_mode(False):
        eye = torch.eye(in_size, device=device)[None, None]
        return F.interpolate(eye, size=(out_size, in_size), mode="bilinear", align_corners=False)[0, 0]


@torch.inference_mode()
def evaluate_2d(
    model: DeepLab,
    images: ImageSet,
    device: torch.device,
    batch_size: int = 16,
    bf16: bool = False,
    reporter: Reporter = NULL,
) -> dict[str, Any]:
    """Pixel mIoU and accuracy of the network on a set of views (nyu40 counting as ScanNet's)."""
    was_training = model.training
    model.eval()
    confusion = np.zeros((41, 41), dtype=np.uint64)
    with reporter.task("validating", total=len(images)) as advance:
        for start in range(0, len(images), batch_size):
            idx = np.arange(start, min(start + batch_size, len(images)))
            colors, labels = images.batch(idx, Augment.none())
            with torch.autocast(device_type=device.type, dtype=torch.bfloat16, enabled=bf16):
                _, logits = model(colors.to(device, memory_format=torch.channels_last))
            pred = upsample(logits.float(), labels.shape[1:]).argmax(1).cpu().numpy()
            lab = labels.numpy()
            keep = lab != IGNORE_INDEX
            confusion += confusion_matrix(index_to_nyu40(lab[keep]), index_to_nyu40(pred[keep]))
            advance(len(idx))
    model.train(was_training)
    return summarize(confusion)


def majority_baseline(train: ImageSet, val: ImageSet) -> dict[str, Any]:
    """Scores of predicting the most frequent training class for every val pixel."""
    majority = int(np.argmax(train.class_counts()))
    lab = val.labels[val.labels != IGNORE_INDEX]
    pred = np.full(lab.shape, majority)
    out = summarize(confusion_matrix(index_to_nyu40(lab), index_to_nyu40(pred)))
    out["class"] = int(index_to_nyu40(np.array([majority]))[0])
    return out


def lr_factor(step: int, total: int, power: float) -> float:
    """The polynomial decay ``(1 − step/total)^power``."""
    return (1.0 - min(step, total) / total) ** power


def _optimizer(cfg: ImageTrainConfig, model: torch.nn.Module) -> torch.optim.Optimizer:
    if cfg.optimizer == "adam":
        return torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    return torch.optim.SGD(model.parameters(), lr=cfg.lr, momentum=0.9, weight_decay=cfg.weight_decay)


def train_image(
    cfg: ImageTrainConfig,
    train_refs: list[SceneRef],
    val_refs: list[SceneRef],
    run_dir: Path,
    views_root: Path,
    device: torch.device | str = "cpu",
    resume: bool = False,
    force: bool = False,
    reporter: Reporter = NULL,
) -> dict[str, Any]:
    """Train (or, with ``resume``, continue) a run in ``run_dir`` on the view sets under
    ``views_root``; returns the summary also written there."""
    cfg.check()
    if not train_refs:
        raise InputError("no training scenes", run_dir)
    device = resolve_device(device)
    seed_everything(cfg.seed)
    keep_freed_memory()
    generator = np.random.default_rng(cfg.seed)  # checkpoints carry it; the data use per-step seeds
    size = (cfg.image_size[0], cfg.image_size[1])
    train = ImageSet.load(
        labelled_views(train_refs, views_root, cfg.sources, 1, reporter),
        size,
        reporter,
        "loading training views",
    )
    val = (
        ImageSet.load(
            labelled_views(val_refs, views_root, cfg.sources, cfg.val_stride, reporter),
            size,
            reporter,
            "loading val views",
        )
        if val_refs
        else None
    )
    if len(train) < cfg.batch_size:
        raise InputError(f"only {len(train)} training views for batch size {cfg.batch_size}", views_root)
    counts = train.class_counts()
    weights = torch.from_numpy(class_weights(counts)).to(device) if cfg.class_weighted else None

    # channels last: oneDNN's fast convolution layout on the CPU (and tensor cores' on CUDA)
    model = build_network(cfg.network).to(device, memory_format=torch.channels_last)
    if cfg.init:
        state, _ = load_weights(cfg.init, "image")
        try:
            model.load_state_dict(state)
        except RuntimeError:
            raise InputError(
                "these weights do not fit the chosen network (another encoder?)", cfg.init
            ) from None
    optimizer = _optimizer(cfg, model)
    steps_per_epoch = len(train) // cfg.batch_size
    total = steps_per_epoch * cfg.epochs
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda s: lr_factor(s, total, cfg.power))
    run = RunDir(run_dir, "image", cfg.to_dict())
    state = run.start(model, optimizer, scheduler, generator, resume, force)
    log = run.log(LOG_FIELDS, resume_step=state.step if resume else None)
    baseline = majority_baseline(train, val) if val is not None and len(val) else None
    info: dict[str, Any] = {
        "train_views": len(train),
        "val_views": len(val) if val is not None else 0,
        "train_scenes": [s.id for s in train_refs],
        "val_scenes": [s.id for s in val_refs],
        "class_pixels": counts.tolist(),
        "majority_baseline": baseline,
    }
    loop = ImageLoop(
        run,
        model,
        optimizer,
        scheduler,
        generator,
        state,
        total,
        log,
        reporter,
        cfg=cfg,
        train=train,
        val=val,
        weights=weights,
        device=device,
        steps_per_epoch=steps_per_epoch,
        info=info,
    )
    model.train()
    loop.run()
    summary = {
        "run_dir": str(run.path),
        "steps": state.step,
        "epochs": cfg.epochs,
        "last_loss": loop.losses[-1] if loop.losses else None,
        "best_val_miou": state.best_score if math.isfinite(state.best_score) else None,
        "history": [{k: h[k] for k in ("epoch", "step", "miou", "accuracy")} for h in loop.history],
        **info,
    }
    run.write_summary(summary)
    return summary


class ImageLoop(TrainingLoop):
    """The 2D network's steps: validation, the last weights and a checkpoint after every epoch."""

    def __init__(
        self,
        *loop: Any,
        cfg: ImageTrainConfig,
        train: ImageSet,
        val: ImageSet | None,
        weights: torch.Tensor | None,
        device: torch.device,
        steps_per_epoch: int,
        info: dict[str, Any],
    ) -> None:
        super().__init__(*loop)
        self.cfg, self.train, self.val, self.weights, self.device = cfg, train, val, weights, device
        self.steps_per_epoch, self.info = steps_per_epoch, info
        self.history: list[dict[str, Any]] = self.state.extra.get("history", [])
        self.epoch, self.speed = 0, 0.0
        self._mark, self._images = time.perf_counter(), 0  # images/s since the epoch began

    def step(self, step: int) -> float:
        if step % self.steps_per_epoch == 0:
            self._mark, self._images = time.perf_counter(), 0
        self.epoch = step // self.steps_per_epoch
        # (inline: a data thread measured slower here, its torch copies contend with the step's)
        colors, labels = step_batch(self.cfg, self.train, step, self.steps_per_epoch)
        with torch.autocast(device_type=self.device.type, dtype=torch.bfloat16, enabled=self.cfg.bf16):
            _, logits = self.model(colors.to(self.device, memory_format=torch.channels_last))
        loss = segmentation_loss(logits, labels.to(self.device), self.weights)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.scheduler.step()
        self._images += len(colors)
        self.speed = self._images / max(time.perf_counter() - self._mark, 1e-9)
        return float(loss.detach())

    def progress(self) -> dict[str, Any]:
        return {"epoch": self.epoch, "loss": float(np.mean(self.losses[-20:])), "img_s": self.speed}

    def _end_of_epoch(self, step: int) -> bool:
        return step % self.steps_per_epoch == 0

    def validate_at(self, step: int) -> bool:
        return self._end_of_epoch(step) and self.val is not None and len(self.val) > 0

    def validate(self) -> dict[str, Any]:
        result = evaluate_2d(self.model, self.val, self.device, bf16=self.cfg.bf16)
        self.history.append({"epoch": self.epoch, "step": self.state.step, **result})
        self.reporter.info(
            f"epoch {self.epoch}: loss {np.mean(self.losses[-self.steps_per_epoch :]):.4f}, "
            f"val mIoU {result['miou']:.4f}, pixel accuracy {result['accuracy']:.4f}"
        )
        return result

    def log_at(self, step: int) -> bool:
        return step % self.cfg.log_every == 0 or self._end_of_epoch(step)

    def log_fields(self) -> dict[str, Any]:
        return {
            "epoch": self.epoch,
            "lr": self.scheduler.get_last_lr()[0],
            "loss": float(np.mean(self.losses[-self.cfg.log_every :])),
            "images_per_s": self.speed,
        }

    def last_at(self, step: int) -> bool:
        return self._end_of_epoch(step)

    def checkpoint_at(self, step: int) -> bool:
        return self._end_of_epoch(step) or step % self.cfg.checkpoint_every == 0

    def extra(self) -> dict[str, Any]:
        return {**self.state.extra, "history": self.history}

    def training(self, val: dict[str, Any] | None) -> dict[str, Any]:
        state = self.state
        best = state.best_score if math.isfinite(state.best_score) else None
        record = {"steps": state.step, "epoch": self.epoch, "best_val_miou": best, **self.info}
        return {**record, "val": val} if val is not None else record


def step_batch(cfg: ImageTrainConfig, train: ImageSet, step: int, steps_per_epoch: int):
    """Step ``step``'s augmented batch (module docstring: it depends on the step alone)."""
    epoch, within = divmod(step, steps_per_epoch)
    order = np.random.default_rng([cfg.seed, epoch]).permutation(len(train))
    idx = order[within * cfg.batch_size : (within + 1) * cfg.batch_size]
    rngs = [np.random.default_rng([cfg.seed, step, b]) for b in range(len(idx))]
    return train.batch(idx, cfg.augment, rngs)
