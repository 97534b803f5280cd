"""Training configs, light to import (the CLI builds its options from these fields without loading
torch). Each is saved in the run folder and inside the weights it produces."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from jpseg.errors import OptionError
from jpseg.image.config import Augment, NetworkConfig
from jpseg.points.config import JointNetConfig, SampleConfig

OPTIMIZERS = ("adam", "sgd")
#: The base learning rate of each optimizer when none is given.
DEFAULT_LR = {"adam": 1e-3, "sgd": 1e-2}


@dataclass
class ImageTrainConfig:
    """Settings of one run (saved in the run folder and inside the weights; ``backproject`` reads
    ``network`` and ``image_size`` from there)."""

    network: dict[str, Any] = field(default_factory=lambda: NetworkConfig().to_dict())
    image_size: list[int] = field(default_factory=lambda: [160, 120])  # network input (width, height)
    sources: list[str] = field(default_factory=lambda: ["synthetic"])
    batch_size: int = 8
    epochs: int = 20
    optimizer: str = "adam"
    lr: float = 1e-3
    weight_decay: float = 1e-4
    power: float = 0.9
    class_weighted: bool = False
    scale: list[float] = field(
        default_factory=lambda: list(Augment.scale)
    )  # augmentation: Augment's defaults
    flip: bool = Augment.flip
    jitter: float = Augment.jitter
    photometric: float = Augment.photometric  # exposure/white balance/saturation/blur/noise/JPEG; 0 = off
    val_stride: int = 1
    log_every: int = 20
    checkpoint_every: int = 200
    bf16: bool = False
    seed: int = 0
    init: str | None = None  # weights file the network started from

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        if self.optimizer not in OPTIMIZERS:
            raise OptionError(
                "--optimizer", f"must be one of {', '.join(OPTIMIZERS)}, not {self.optimizer!r}"
            )
        w, h = self.image_size
        if w < 16 or h < 16:
            raise OptionError("--image-size", f"{w}x{h} is too small (at least 16x16)")
        lo, hi = self.scale
        if not 0 < lo <= hi:
            raise OptionError("--scale", f"{lo}..{hi} is not a valid range")
        for option, value in (
            ("--batch-size", self.batch_size),
            ("--epochs", self.epochs),
            ("--val-stride", self.val_stride),
        ):
            if value < 1:
                raise OptionError(option, f"must be at least 1, not {value}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @property
    def augment(self) -> Augment:
        return Augment(
            scale=(self.scale[0], self.scale[1]),
            flip=self.flip,
            jitter=self.jitter,
            photometric=self.photometric,
        )


@dataclass
class PointsTrainConfig:
    """Settings of one training run (saved in the run folder and inside the weights)."""

    network: JointNetConfig = field(default_factory=JointNetConfig)
    sample: SampleConfig = field(default_factory=SampleConfig)
    batch_size: int = 6
    lr: float = 1e-3
    lr_schedule: str = "step"  # "step": × lr_decay every lr_step steps; "poly": (1 − t/T)^0.9
    lr_decay: float = 0.9
    lr_step: int = 2000
    steps: int | None = None
    epochs: int = 501  # one sample per training scene each; ``steps``, when given, overrides it
    seed: int = 0
    source: str = "synthetic"  # pose source of the image features (features_dir)
    val_every: int = 500
    log_every: int = 10
    checkpoint_every: int = 100
    bf16: bool = False  # bfloat16 autocast (CPU AMX / CUDA)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (tuples as lists), as the run folder and the weights store it."""
        return json.loads(json.dumps(asdict(self)))
