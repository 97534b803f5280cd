"""What both trainings share: the loop (:class:`TrainingLoop`: step, validate, keep the best, log,
checkpoint, resume), seeds and RNG state, resumable checkpoints, logs, best/last weights.

A run folder holds ``resume.pt`` (model, optimiser, scheduler, step, epoch, RNG: everything that
``--resume`` needs), ``last.safetensors`` and ``best.safetensors`` (jpseg weights files),
``log.csv`` (one row per logged step) and ``summary.json``.

Under torchrun every process runs the loop; the helpers below are no-ops in a single process.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import random
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from jpseg.errors import InputError
from jpseg.io.atomic import atomic_path, write_json, write_text
from jpseg.progress import Reporter
from jpseg.weights import save_weights

RESUME_FILE = "resume.pt"
LOG_FILE = "log.csv"
SUMMARY_FILE = "summary.json"


def distributed() -> tuple[int, int, bool]:
    """(rank, world size, whether this call started torch.distributed): under torchrun it
    initialises the process group (NCCL on CUDA, else Gloo) unless the caller already has."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1, False
    import torch.distributed as dist

    started = not dist.is_initialized()
    if started:
        dist.init_process_group("nccl" if torch.cuda.is_available() else "gloo")
    return dist.get_rank(), world, started


def end_distributed() -> None:
    """Wait for every process (rank 0 writes the last files), then close the process group, so
    that no process exits while a peer still talks to it."""
    import torch.distributed as dist

    dist.barrier()
    dist.destroy_process_group()


def _world() -> int:
    import torch.distributed as dist

    return dist.get_world_size() if dist.is_available() and dist.is_initialized() else 1


def mean_over_ranks(value: torch.Tensor) -> float:
    """A scalar averaged over all processes (for the log), or this process's value."""
    world = _world()
    if world > 1:
        import torch.distributed as dist

        value = value.clone()
        dist.all_reduce(value)
        value /= world
    return float(value)


def sum_over_ranks(counts: np.ndarray, device: torch.device) -> np.ndarray:
    """Integer counts (a confusion matrix) summed over all processes, or ``counts`` themselves."""
    if _world() == 1:
        return counts
    import torch.distributed as dist

    total = torch.from_numpy(counts.astype(np.int64)).to(device)  # NCCL reduces CUDA tensors only
    dist.all_reduce(total)
    return total.cpu().numpy().astype(counts.dtype)


def broadcast_buffers(model: torch.nn.Module) -> None:
    """Copy rank 0's buffers (BatchNorm running statistics) to every process. DDP does so before
    each forward, but each process then updates them from its own batch: after this call every
    process holds the model that rank 0 saves and validates the same network."""
    if _world() == 1:
        return
    import torch.distributed as dist

    for b in _unwrap(model).buffers():
        dist.broadcast(b, 0)


def seed_everything(seed: int) -> np.random.Generator:
    """Seed Python, numpy and torch (CPU and CUDA); return a numpy Generator for data sampling."""
    random.seed(seed)
    np.random.seed(seed % 2**32)
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def capture_rng(generator: np.random.Generator) -> dict[str, Any]:
    """Every RNG state a training run draws from, for an exact resume."""
    state: dict[str, Any] = {
        "python": random.getstate(),
        "numpy_generator": generator.bit_generator.state,
        "torch": torch.get_rng_state(),
    }
    if torch.cuda.is_available():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def restore_rng(state: dict[str, Any], generator: np.random.Generator) -> None:
    """Undo :func:`capture_rng` (into ``generator`` and the global RNGs)."""
    random.setstate(_as_tuple(state["python"]))
    generator.bit_generator.state = state["numpy_generator"]
    torch.set_rng_state(state["torch"])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


def _as_tuple(value: Any) -> Any:
    return tuple(_as_tuple(v) for v in value) if isinstance(value, list | tuple) else value


@dataclass
class ResumeState:
    """What ``resume.pt`` holds besides the RNG: progress counters and the best score so far."""

    step: int = 0
    epoch: int = 0
    best_score: float = -math.inf
    extra: dict[str, Any] = field(default_factory=dict)


class RunDir:
    """A training run's folder: resumable checkpoints, weights, log and summary."""

    def __init__(self, path: str | Path, kind: str, config: dict[str, Any]):
        self.path = Path(path)
        self.kind = kind
        self.config = config
        self.path.mkdir(parents=True, exist_ok=True)

    @property
    def resume_path(self) -> Path:
        return self.path / RESUME_FILE

    def check_loss(self, loss: float, step: int) -> None:
        """Stop a training whose loss is no longer finite, with one line; what it saved stays."""
        if not math.isfinite(loss):
            raise InputError(
                f"the training diverged: loss {loss} at step {step} (try a lower --lr); "
                "its checkpoints and weights saved before stay as they were",
                self.path,
            )

    def log(self, fields: list[str], resume_step: int | None) -> CsvLog:
        """The run's ``log.csv`` (rows after ``resume_step`` dropped when resuming)."""
        return CsvLog(self.path / LOG_FILE, fields, resume_step)

    def save_resume(
        self,
        model: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        scheduler: Any,
        state: ResumeState,
        generator: np.random.Generator,
    ) -> None:
        """Write ``resume.pt`` atomically (torch format, loaded back with ``weights_only=True``)."""
        payload = {
            "kind": self.kind,
            "config": json.dumps(self.config),
            "model": _unwrap(model).state_dict(),
            "optimizer": optimizer.state_dict(),
            "scheduler": scheduler.state_dict() if scheduler is not None else None,
            "state": {
                "step": state.step,
                "epoch": state.epoch,
                "best_score": state.best_score,
                "extra": json.dumps(state.extra),
            },
            "rng": capture_rng(generator),
        }
        with atomic_path(self.resume_path) as tmp:
            torch.save(payload, tmp)

    def start(
        self,
        model: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        scheduler: Any,
        generator: np.random.Generator,
        resume: bool,
        force: bool,
    ) -> ResumeState:
        """Begin a run: restore it with ``resume``; refuse to overwrite a run there unless ``force``."""
        if resume:
            return self.load_resume(model, optimizer, scheduler, generator)
        if self.resume_path.exists() and not force:
            raise InputError(
                "run folder already holds a run: pass --resume to continue it, --force to start "
                "over, or choose another folder",
                self.path,
            )
        return ResumeState()

    def load_resume(
        self,
        model: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        scheduler: Any,
        generator: np.random.Generator,
    ) -> ResumeState:
        """Restore model, optimiser, scheduler and RNG from ``resume.pt``; return the counters."""
        if not self.resume_path.is_file():
            raise InputError("no resume.pt to resume from (start without --resume)", self.path)
        try:
            payload = torch.load(self.resume_path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise InputError(f"cannot read checkpoint ({type(exc).__name__})", self.resume_path) from None
        if payload.get("kind") != self.kind:
            raise InputError(
                f"checkpoint is for {payload.get('kind')!r} training, not {self.kind!r}", self.resume_path
            )
        if json.loads(payload["config"]) != self.config:
            raise InputError(
                "checkpoint was made with other settings; resume with the same options "
                "or start a new run folder",
                self.resume_path,
            )
        _unwrap(model).load_state_dict(payload["model"])
        optimizer.load_state_dict(payload["optimizer"])
        if scheduler is not None and payload["scheduler"] is not None:
            scheduler.load_state_dict(payload["scheduler"])
        restore_rng(payload["rng"], generator)
        s = payload["state"]
        return ResumeState(int(s["step"]), int(s["epoch"]), float(s["best_score"]), json.loads(s["extra"]))

    def save_weights(self, name: str, model: torch.nn.Module, training: dict[str, Any]) -> Path:
        """Write ``<name>.safetensors`` (``best`` or ``last``) in the jpseg weights format."""
        path = self.path / f"{name}.safetensors"
        save_weights(path, _unwrap(model).state_dict(), self.kind, self.config, training)
        return path

    def write_summary(self, summary: dict[str, Any]) -> None:
        write_json(self.path / SUMMARY_FILE, summary)


class TrainingLoop(ABC):
    """The loop both trainers run: a step, then (when due) validation, keeping the best weights,
    a log row, the last weights and a checkpoint, in that order, until ``total`` steps; a resumed
    run continues from ``state``. Only rank 0 writes files. A trainer subclasses it with what
    differs: the step itself and when each of the rest is due."""

    def __init__(
        self,
        run: RunDir,
        model: torch.nn.Module,
        optimizer: torch.optim.Optimizer,
        scheduler: Any,
        generator: np.random.Generator,
        state: ResumeState,
        total: int,
        log: CsvLog | None,
        reporter: Reporter,
        rank: int = 0,
    ) -> None:
        self.run_dir, self.model, self.optimizer, self.scheduler = run, model, optimizer, scheduler
        self.generator, self.state, self.total, self.log, self.reporter = (
            generator,
            state,
            total,
            log,
            reporter,
        )
        self.rank = rank
        self.losses: list[float] = []  # of this session's steps

    # -- what a trainer says -----------------------------------------------------------------
    @abstractmethod
    def step(self, step: int) -> float:
        """Optimise step ``step`` (0-based); its loss (averaged over the processes)."""

    def progress(self) -> dict[str, Any]:
        """The progress bar's fields after a step."""
        return {"loss": self.losses[-1]}

    @abstractmethod
    def log_fields(self) -> dict[str, Any]:
        """The log row of the step just done (called only for the steps logged)."""

    def validate_at(self, step: int) -> bool:
        """Whether to validate after step ``step`` (1-based, as counted in the log)."""
        return False

    @abstractmethod
    def validate(self) -> dict[str, Any]:
        """The current network's scores on the validation scenes (``miou``, ``accuracy``, ...)."""

    def log_at(self, step: int) -> bool:
        return False

    def last_at(self, step: int) -> bool:
        """Whether to write ``last.safetensors`` after step ``step``."""
        return False

    def checkpoint_at(self, step: int) -> bool:
        return False

    @abstractmethod
    def training(self, val: dict[str, Any] | None) -> dict[str, Any]:
        """The ``training`` record of weights written now (``val``: the scores that made them best)."""

    def extra(self) -> dict[str, Any]:
        """What ``resume.pt`` keeps beside the counters."""
        return self.state.extra

    # -- the loop ----------------------------------------------------------------------------
    def run(self) -> None:
        state = self.state
        with self.reporter.task("training", total=self.total) as advance:
            advance(state.step)
            while state.step < self.total:
                loss = self.step(state.step)
                state.step += 1
                self.run_dir.check_loss(loss, state.step)
                self.losses.append(loss)
                advance(1, **self.progress())
                row: dict[str, Any] = {}
                if self.validate_at(state.step):
                    scores = self.validate()
                    row = {"val_miou": scores["miou"], "val_accuracy": scores["accuracy"]}
                    if scores["miou"] > state.best_score:
                        state.best_score = scores["miou"]
                        if self.rank == 0:
                            self.run_dir.save_weights("best", self.model, self.training(scores))
                if self.rank != 0:
                    continue
                if row or self.log_at(state.step):
                    self.log.log(state.step, **self.log_fields(), **row)
                if self.last_at(state.step):
                    self.run_dir.save_weights("last", self.model, self.training(None))
                if self.checkpoint_at(state.step):
                    state.extra = self.extra()
                    self.run_dir.save_resume(
                        self.model, self.optimizer, self.scheduler, state, self.generator
                    )


def _unwrap(model: torch.nn.Module) -> torch.nn.Module:
    """The module inside a DistributedDataParallel wrapper (or the module itself)."""
    return getattr(model, "module", model)


class CsvLog:
    """``log.csv`` with a fixed header and a last column ``elapsed_s``, the run's wall-clock seconds
    so far (learning curves against training time); on resume, rows after the resumed step are
    dropped so that the log reads as one uninterrupted run, and the clock continues from the last
    kept row."""

    def __init__(self, path: str | Path, fields: list[str], resume_step: int | None = None):
        self.path = Path(path)
        self.fields = ["step", *fields, "elapsed_s"]
        rows: list[dict[str, str]] = []
        if resume_step is not None and self.path.is_file():
            with open(self.path, newline="") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["step"]) <= resume_step]
        self._rows = rows
        self._clock = time.perf_counter() - (float(rows[-1].get("elapsed_s") or 0) if rows else 0.0)
        self._flush()

    def log(self, step: int, **values: Any) -> None:
        row = {k: _fmt(v) for k, v in values.items()}
        self._rows.append({"step": str(step), **row, "elapsed_s": f"{time.perf_counter() - self._clock:.1f}"})
        self._flush()

    def _flush(self) -> None:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=self.fields, extrasaction="ignore", lineterminator="\n")
        writer.writeheader()
        writer.writerows(self._rows)
        write_text(self.path, buf.getvalue())


def _fmt(v: Any) -> str:
    return f"{v:.6g}" if isinstance(v, float) else str(v)
