"""The 2D network's shape and its training augmentation, light to import (the CLI builds its
options from these fields without loading torch)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields
from typing import Any

from jpseg.classes import NUM_CLASSES

#: The channel count of the feature map back-projection uses (the joint network's input width).
FEATURE_CHANNELS = 256
ENCODERS = ("small", "large")


@dataclass
class NetworkConfig:
    """Shape of the network; saved inside weights files so they rebuild the same module."""

    encoder: str = "small"
    aspp_channels: int = 128
    aspp_rates: list[int] = field(default_factory=lambda: [6, 12, 18])
    low_level_channels: int = 48
    decoder_channels: int = 128
    feature_channels: int = FEATURE_CHANNELS
    num_classes: int = NUM_CLASSES
    dropout: float = 0.1

    @classmethod
    def preset(cls, encoder: str) -> NetworkConfig:
        """The default config of an encoder: ``small`` narrows ASPP/decoder to 128 channels for the
        CPU; ``large`` keeps the paper's 256 everywhere."""
        if encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {ENCODERS}, got {encoder!r}")
        if encoder == "large":
            return cls(encoder="large", aspp_channels=256, decoder_channels=256)
        return cls()

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NetworkConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(data) - known
        if unknown:
            raise ValueError(f"unknown network settings: {sorted(unknown)}")
        return cls(**data)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Augment:
    """Training augmentation; ``Augment.none()`` for evaluation."""

    scale: tuple[float, float] = (0.75, 1.5)
    flip: bool = True
    jitter: float = 0.25
    photometric: float = 1.0

    @classmethod
    def none(cls) -> Augment:
        return cls(scale=(1.0, 1.0), flip=False, jitter=0.0, photometric=0.0)
