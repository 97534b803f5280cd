"""Settings of the sliding window (paper sections 3.3, 5.2), light to import (the CLI builds its
options from them without loading torch)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from jpseg.options import SEED_RANGE, check_settings, setting

COVER_MODES = ("interpolate", "chunks")


@dataclass(frozen=True)
class WindowSettings:
    """Sliding-window geometry and batching; defaults are the paper's numbers."""

    window: float = setting(1.5, "Window core size (m).", above=0)
    stride: float = setting(0.45, "Window stride in x and y (m).", above=0)
    padding: float = setting(
        0.5, "Padding of the scene extent (m; the paper's, the authors' code used 0.75).", min=0
    )
    margin: float = 0.2  # context around the core (m), as the training samples have
    scene_samples: int = setting(
        1, "Passes over every window, each voting, each window with a fresh scene sample.", min=1
    )
    #: None: what the point weights record (``training.inference.rotations``), else 1
    rotations: int | None = setting(
        None,
        "Passes with the scene turned about z by 360/N degrees more each (its own windows), each voting.",
        min=1,
        shown="what the point weights record, else 1",
    )
    batch_size: int = setting(8, "Network inputs per batch.", min=1)
    cover: str = setting(
        "interpolate",
        "interpolate: one network input per window, the other core vertices by 3-NN; chunks: every "
        "vertex through the network.",
        choices=COVER_MODES,
    )
    seed: int = setting(0, "Seed of the window and scene samples.", **SEED_RANGE)
    #: bfloat16 autocast of the network (AMX CPUs, recent GPUs); sums stay float32
    bf16: bool = setting(
        False,
        "bfloat16 point network (faster for wide networks on AMX CPUs and GPUs; labels agree with float32 "
        "on ~99.5 % of vertices).",
    )

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
