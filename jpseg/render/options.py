"""Settings of a render, light to import (the CLI builds its options from them without loading
open3d)."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from jpseg.errors import OptionError
from jpseg.io.layout import POSE_SOURCES

WIDTH, HEIGHT = 640, 480  # ScanNet's depth camera, the paper's view size
SHADINGS = ("smooth", "flat")


@dataclass(frozen=True)
class RenderOptions:
    """Settings of one render; defaults are the paper's (640x480 views, every valid greedy pick).
    Every field but ``threads`` is recorded in the view set's stamp."""

    poses: str = "synthetic"
    width: int = WIDTH
    height: int = HEIGHT
    intrinsics: str = "depth"
    frame_skip: int = 20
    shading: str = "smooth"
    max_views: int | None = None
    coverage: float | None = None
    score_scale: int = 4
    jpeg_quality: int = 95
    threads: int = 0  # ray-casting threads (0 = open3d's choice); does not change the views

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        if self.poses not in POSE_SOURCES:
            raise OptionError(
                "--source", f"unknown pose source {self.poses!r} (choose from {', '.join(POSE_SOURCES)})"
            )
        if self.intrinsics not in ("depth", "color"):
            raise OptionError("--intrinsics", f"must be 'depth' or 'color', not {self.intrinsics!r}")
        if self.shading not in SHADINGS:
            raise OptionError("--shading", f"must be one of {', '.join(SHADINGS)}, not {self.shading!r}")
        if self.width < 8 or self.height < 8:
            raise OptionError("--view-size", f"{self.width}x{self.height} is too small (at least 8x8)")
        for option, value in (
            ("--frame-skip", self.frame_skip),
            ("--score-scale", self.score_scale),
            ("--max-views", self.max_views),
        ):
            if value is not None and value < 1:
                raise OptionError(option, f"must be at least 1, not {value}")
        if self.coverage is not None and not 0 < self.coverage <= 1:
            raise OptionError("--coverage", f"must be in (0, 1], not {self.coverage}")
        if self.poses == "sfm" and (self.max_views is not None or self.coverage is not None):
            raise OptionError(
                "--max-views",
                "--max-views and --coverage select synthetic views; SfM renders every frame kept",
            )
        if not 1 <= self.jpeg_quality <= 100:
            raise OptionError("--jpeg-quality", f"must be 1..100, not {self.jpeg_quality}")
        if self.threads < 0:
            raise OptionError("--threads", f"must be 0 (all) or more, not {self.threads}")

    def stamp_settings(self) -> dict[str, Any]:
        """The settings that change the views (what the stamp and point weights record)."""
        settings = asdict(self)
        del settings["threads"]
        return settings
