"""The Options of the stages: the single source of their defaults, each with ``check()``.
Light to import, so the CLI builds its options from these fields without loading torch or open3d
(``RenderOptions`` lives in :mod:`jpseg.render.options`, ``WindowSettings`` in
:mod:`jpseg.points.settings`, for the same reason)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from jpseg.errors import OptionError
from jpseg.io.layout import POSE_SOURCES, output_root, predictions_dir, reports_dir
from jpseg.io.scannet import check_split
from jpseg.points.settings import WindowSettings

UP_AXES = ("z", "y")


@dataclass(frozen=True)
class BackprojectOptions:
    """Settings of one back-projection; ``weights`` None means the bundled image weights."""

    weights: Path | None = None
    source: str = "synthetic"
    labels: bool = False  # also write the 2D-only prediction (benchmark .txt + labelled PLY)
    batch_size: int = 8
    threads: int = 0  # ray-casting threads (0 = open3d's choice)
    device: str = "cpu"

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        if self.source not in POSE_SOURCES:
            raise OptionError("--source", f"must be one of {', '.join(POSE_SOURCES)}, not {self.source!r}")
        if self.batch_size < 1:
            raise OptionError("--batch-size", f"must be at least 1, not {self.batch_size}")
        if self.threads < 0:
            raise OptionError("--threads", f"must be 0 (all) or more, not {self.threads}")

    def weights_path(self) -> Path:
        from jpseg.weights import BUNDLED_IMAGE, bundled_weights

        return Path(self.weights) if self.weights is not None else bundled_weights(BUNDLED_IMAGE)


@dataclass(frozen=True)
class PredictOptions:
    """Everything ``jpseg predict`` decides for a scene besides the scene itself. ``None`` means
    "what the point weights record" (bundled weights when ``weights`` is None)."""

    weights: Path | None = None
    image_weights: Path | None = None
    source: str | None = None
    max_views: int | None = None
    view_size: tuple[int, int] | None = None
    windows: WindowSettings = field(default_factory=WindowSettings)
    up: str = "z"
    scale: float = 1.0
    max_windows: int = 5000
    save_scores: bool = False
    device: str = "cpu"
    allow_mismatch: bool = False
    resume: bool = False  # keep a finished prediction whose stamp matches (``--continue``)

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        if self.up not in UP_AXES:
            raise OptionError("--up", f"must be one of {', '.join(UP_AXES)}, not {self.up!r}")
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise OptionError("--scale", f"must be a positive number, not {self.scale}")
        if self.source is not None and self.source not in POSE_SOURCES:
            raise OptionError("--source", f"must be one of {', '.join(POSE_SOURCES)}, not {self.source!r}")
        if self.max_views is not None and self.max_views < 1:
            raise OptionError("--max-views", f"must be at least 1, not {self.max_views}")
        if self.view_size is not None and min(self.view_size) < 8:
            raise OptionError(
                "--view-size", f"{self.view_size[0]}x{self.view_size[1]} is too small (at least 8x8)"
            )
        if self.max_windows < 1:
            raise OptionError("--max-windows", f"must be at least 1, not {self.max_windows}")
        self.windows.check()

    def weights_path(self) -> Path:
        from jpseg.weights import BUNDLED_POINTS, bundled_weights

        return Path(self.weights) if self.weights is not None else bundled_weights(BUNDLED_POINTS)


@dataclass(frozen=True)
class EvaluateOptions:
    """What to score: ``pred`` (default ``<out>/predictions``) against ``gt`` or a ``split``."""

    pred: Path | None = None
    gt: Path | None = None
    split: str | None = None
    data_root: Path | None = None
    out: Path | None = None
    output_file: Path | None = None
    partial: bool = False

    def check(self) -> None:
        if (self.gt is None) == (self.split is None):
            raise OptionError("--gt", "give exactly one of --gt DIR or --split NAME")
        if self.split is not None:
            check_split(self.split)

    def pred_dir(self) -> Path:
        return Path(self.pred) if self.pred is not None else predictions_dir(output_root(self.out))

    def report_paths(self) -> tuple[Path, Path]:
        """The official-layout report and its JSON twin."""
        pred = self.pred_dir()
        report = (
            Path(self.output_file)
            if self.output_file
            else reports_dir(pred.resolve().parent) / f"{pred.resolve().name}.txt"
        )
        json_path = report.with_suffix(".json")
        if json_path == report:
            json_path = report.with_name(report.name + ".summary.json")
        return report, json_path
