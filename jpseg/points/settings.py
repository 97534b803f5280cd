"""Settings of the sliding window (paper sections 3.3, 5.2), light to import (the CLI builds its
options from them without loading torch)."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from jpseg.errors import OptionError

COVER_MODES = ("interpolate", "chunks")


@dataclass(frozen=True)
class WindowSettings:
    """Sliding-window geometry and batching; defaults are the paper's numbers."""

    window: float = 1.5
    stride: float = 0.45
    padding: float = 0.5
    margin: float = 0.2
    scene_samples: int = 1
    batch_size: int = 8
    cover: str = "interpolate"
    seed: int = 0
    bf16: bool = False  # bfloat16 autocast of the network (AMX CPUs, recent GPUs); sums stay float32

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        for option, value in (("--window", self.window), ("--stride", self.stride)):
            if not (math.isfinite(value) and value > 0):
                raise OptionError(option, f"must be a positive length in metres, not {value}")
        for option, value in (("--padding", self.padding), ("--margin", self.margin)):
            if not (math.isfinite(value) and value >= 0):
                raise OptionError(option, f"must be 0 or more (metres), not {value}")
        for option, value in (("--scene-samples", self.scene_samples), ("--batch-size", self.batch_size)):
            if value < 1:
                raise OptionError(option, f"must be at least 1, not {value}")
        if self.cover not in COVER_MODES:
            raise OptionError("--cover", f"must be one of {', '.join(COVER_MODES)}, not {self.cover!r}")
