"""Training configs and the settings of a training run, light to import (the CLI builds its options
from these fields without loading torch). A config is saved in the run folder and inside the
weights it produces; the run settings (folder, device, resume) are not."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from jpseg.device import check_device
from jpseg.errors import OptionError
from jpseg.image.config import ENCODERS, Augment, NetworkConfig
from jpseg.io.layout import POSE_SOURCES, output_root
from jpseg.io.scannet import SceneRef, check_split, data_root_from, resolve_scenes
from jpseg.options import (
    SEED_RANGE,
    check_settings,
    data_root_setting,
    device_setting,
    out_setting,
    setting,
    split_setting,
)
from jpseg.points.config import ABLATIONS, PRESETS, JointNetConfig, SampleConfig
from jpseg.render.options import ViewSize

OPTIMIZERS = ("adam", "sgd")
#: The base learning rate of each optimizer when none is given.
DEFAULT_LR = {"adam": 1e-3, "sgd": 1e-2}
#: pixels: the smallest network input side the 2D network's strides leave a feature map for
MIN_IMAGE_SIDE = 16


def parse_size(text: str) -> list[int]:
    """``"160x120"`` -> ``[160, 120]`` (the list the run folder and the weights record)."""
    size = ViewSize.parse(text)
    return [size.width, size.height]


@dataclass
class ImageTrainConfig:
    """Settings of one run (saved in the run folder and inside the weights; ``backproject`` reads
    ``network`` and ``image_size`` from there). ``lr`` None is the optimizer's DEFAULT_LR."""

    network: dict[str, Any] = field(default_factory=lambda: NetworkConfig().to_dict())
    image_size: list[int] = setting(
        default_factory=lambda: [160, 120],
        help="Network input WIDTHxHEIGHT; views are resized to it (backproject uses it too).",
        parse=parse_size,
        metavar="WxH",
    )
    sources: list[str] = setting(
        default_factory=lambda: ["synthetic"],
        help="View sets to train on; repeatable.",
        flags="--source",
        choices=POSE_SOURCES,
        multiple=True,
    )
    batch_size: int = setting(8, "Images per step.", min=1)
    epochs: int = setting(20, "Passes over the training views.", min=1)
    optimizer: str = setting("adam", "Adam, or SGD with momentum 0.9.", choices=OPTIMIZERS)
    lr: float | None = setting(
        None,
        "Base learning rate.",
        above=0,
        shown=", ".join(f"{k} {v:g}" for k, v in DEFAULT_LR.items()),
    )
    weight_decay: float = setting(1e-4, "L2 weight decay.", min=0)
    power: float = 0.9  # of the polynomial learning-rate decay
    class_weighted: bool = setting(False, "Weight the loss by 1/ln(1.2 + class pixel share).")
    scale: list[float] = setting(
        default_factory=lambda: list(Augment.scale),
        help="Random scale range of the augmentation (1 1: none).",
        nargs=2,
        above=0,
    )
    flip: bool = setting(Augment.flip, "Random horizontal flips.", flags="--flip/--no-flip")
    jitter: float = setting(
        Augment.jitter, "Colour jitter amount (brightness, contrast, saturation).", min=0, max=1
    )
    photometric: float = setting(
        Augment.photometric,
        "Strength of the camera-like augmentation: exposure, white balance, saturation, blur, sensor "
        "noise and JPEG re-encoding (0: off).",
        min=0,
        max=2,
    )
    val_stride: int = setting(1, "Validate on every N-th view of each val scene.", min=1)
    log_every: int = 20
    checkpoint_every: int = 200
    bf16: bool = setting(False, "bfloat16 autocast (AMX CPUs and recent GPUs).")
    seed: int = setting(0, "Seed of the initialisation, the order and the augmentation.", **SEED_RANGE)
    init: str | None = setting(None, "Start from these image weights.")  # (recorded: where it started)

    def __post_init__(self) -> None:
        if self.lr is None:
            self.lr = DEFAULT_LR.get(self.optimizer, DEFAULT_LR["adam"])

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
        w, h = self.image_size
        if min(w, h) < MIN_IMAGE_SIDE:
            raise OptionError(
                "--image-size", f"{w}x{h} is too small (at least {MIN_IMAGE_SIDE}x{MIN_IMAGE_SIDE})"
            )
        if max(w, h) > ViewSize.MAX_SIDE:
            raise OptionError(
                "--image-size", f"{w}x{h}: width and height must be at most {ViewSize.MAX_SIDE}"
            )
        lo, hi = self.scale
        if not lo <= hi:
            raise OptionError("--scale", f"{lo}..{hi} is not a valid range")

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
    batch_size: int = setting(6, "Samples per step (per process).", min=1)
    lr: float = setting(1e-3, "Base learning rate (Adam).", above=0)
    lr_schedule: str = setting(
        "step",
        "step: x0.9 every 2000 steps (paper); poly: (1-t/T)^0.9 (authors' code).",
        choices=("step", "poly"),
    )
    lr_decay: float = 0.9  # "step": × lr_decay every lr_step steps
    lr_step: int = 2000
    steps: int | None = setting(None, "Training steps (instead of --epochs).", min=1)
    epochs: int = setting(501, "Epochs (one sample per training scene each); --steps overrides it.", min=1)
    seed: int = setting(0, "Seed of the initialisation and the samples.", **SEED_RANGE)
    source: str = setting(
        "synthetic", "Which view set's back-projected features to read.", choices=POSE_SOURCES
    )
    val_every: int = setting(500, "Steps between validations.", min=1)
    log_every: int = setting(10, "Steps between log rows.", min=1)
    checkpoint_every: int = setting(100, "Steps between checkpoints (resume.pt).", min=1)
    bf16: bool = setting(False, "bfloat16 autocast (AMX CPUs, GPUs); the loss runs a few % above float32's.")
    init: str | None = setting(
        None, "Start from these point weights (of the same preset and ablation): fine-tuning."
    )  # (recorded: where it started)

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
        self.sample.check()

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (tuples as lists), as the run folder and the weights store it."""
        return json.loads(json.dumps(asdict(self)))


@dataclass(frozen=True)
class TrainingScenes:
    """The scenes a training reads (paths and/or a split; validation scenes likewise) and the
    output root holding their views or features."""

    paths: tuple[str, ...] = setting((), "Training scenes (folders or meshes).", argument=True)
    split: str | None = split_setting("Train on this split of --data-root (train, when no SCENES are given).")
    val: tuple[str, ...] = setting((), "A validation scene (folder or mesh); repeatable.", multiple=True)
    val_split: str | None = split_setting(
        "Validate on this split of --data-root (train image: val, when neither --val nor SCENES are given)."
    )
    data_root: Path | None = data_root_setting()
    out: Path | None = out_setting()

    def check(self) -> None:
        if self.split is not None:
            check_split(self.split)
        if self.val_split is not None:
            check_split(self.val_split, "--val-split")

    def train_refs(self) -> list[SceneRef]:
        return resolve_scenes(
            self.paths, data_root_from(self.data_root), self.split or (None if self.paths else "train")
        )

    def val_refs(self, default_split: str | None = None) -> list[SceneRef]:
        """The validation scenes; ``default_split`` when none are named and no SCENES are given."""
        split = self.val_split or (None if self.val or self.paths else default_split)
        return resolve_scenes(self.val, data_root_from(self.data_root), split) if self.val or split else []

    def root(self) -> Path:
        return output_root(self.out)


@dataclass(frozen=True)
class TrainRun:
    """Where a training runs and whether it continues: what no weights record."""

    resume: bool = setting(False, "Continue the run in the run folder.")
    force: bool = setting(False, "Start over even if the run folder holds a run.")
    device: str = device_setting()

    def check(self) -> None:
        check_settings(self)
        check_device(self.device)


@dataclass(frozen=True)
class ImageRun(TrainRun):
    """``jpseg train image``'s run settings: the encoder picks the network's preset."""

    run: Path | None = setting(None, "Run folder: checkpoints, weights, log.", shown="OUT/runs/image-ENCODER")
    encoder: str = setting(
        NetworkConfig.encoder, "small: CPU default; large: ResNet-34-style, for GPUs.", choices=ENCODERS
    )
    threads: int = setting(0, "torch CPU threads (0 = torch's default).", min=0)

    def folder(self, out: Path) -> Path:
        return Path(self.run) if self.run is not None else out / "runs" / f"image-{self.encoder}"


@dataclass(frozen=True)
class PointsRun(TrainRun):
    """``jpseg train points``' run settings: the preset and Table 3 row pick the network."""

    run: Path | None = setting(None, "Run folder: checkpoints, weights, log.", shown="OUT/runs/points-PRESET")
    preset: str = setting(JointNetConfig.preset, "The network's size.", choices=tuple(PRESETS))
    ablation: str = setting(
        "full",
        "Table 3 inputs: xyz (PointNet++), xyz+gc (+scene encoder), normal (xyz+n), global (xyz+n+gc), "
        "xyz+n+d (+image features, no scene encoder), full (all).",
        choices=tuple(ABLATIONS),
    )

    def folder(self, out: Path) -> Path:
        return Path(self.run) if self.run is not None else out / "runs" / f"points-{self.preset}"


@dataclass(frozen=True)
class AverageSettings:
    """``jpseg train average``: point weights of one network, the file their mean goes to, and the
    training scenes whose windows estimate the averaged network's BatchNorm statistics again."""

    weights: tuple[str, ...] = setting((), "Point weights files of one network.", argument=True)
    output: Path | None = setting(None, "The weights file to write (required).", metavar="FILE")
    split: str = setting("train", "The split of --data-root whose windows re-estimate BatchNorm.")
    data_root: Path | None = data_root_setting()
    out: Path | None = out_setting()
    bn_batches: int = setting(
        150, "Batches of training windows to re-estimate BatchNorm on (0: average it too).", min=0
    )
    seed: int = setting(0, "Seed of those windows.", **SEED_RANGE)
    device: str = device_setting()

    def check(self) -> None:
        check_settings(self)
        check_device(self.device)
        check_split(self.split)
        if not self.weights:
            raise OptionError("WEIGHTS", "name the point weights files to average")
        if self.output is None:
            raise OptionError("--output", "name the weights file to write")
        if any(Path(w).resolve() == Path(self.output).resolve() for w in self.weights):
            raise OptionError("--output", f"{self.output} is one of the files to average (inputs are kept)")
