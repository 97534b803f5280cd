"""Settings of a render and the size of a view, light to import (the CLI builds its options from
them without loading open3d)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from jpseg.errors import OptionError
from jpseg.io.layout import POSE_SOURCES
from jpseg.options import check_settings, setting

#: ScanNet's depth camera frame in pixels (the scan cameras' default size, the paper's view size)
WIDTH, HEIGHT = 640, 480
SHADINGS = ("smooth", "flat")
INTRINSICS = ("depth", "color")


@dataclass(frozen=True)
class ViewSize:
    """The width and height of a view in pixels, written ``WIDTHxHEIGHT``."""

    width: int
    height: int

    #: pixels: at least this many a side (smaller views see too little to score a candidate)
    MIN_SIDE = 8
    #: pixels: at most this many a side (ScanNet's colour frames are 1296 x 968)
    MAX_SIDE = 4096

    @classmethod
    def parse(cls, text: str) -> ViewSize:
        """``"160x120"`` -> ``ViewSize(160, 120)``; ValueError for text of another shape."""
        try:
            width, height = (int(v) for v in str(text).lower().split("x"))
        except ValueError:
            raise ValueError(f"{text!r} is not WIDTHxHEIGHT (e.g. 160x120)") from None
        return cls(width, height)

    def check(self, option: str = "--view-size") -> None:
        """OptionError (naming ``option``) for a side outside MIN_SIDE..MAX_SIDE."""
        if min(self.width, self.height) < self.MIN_SIDE:
            raise OptionError(option, f"{self} is too small (at least {self.MIN_SIDE}x{self.MIN_SIDE})")
        if max(self.width, self.height) > self.MAX_SIDE:
            raise OptionError(option, f"{self}: width and height must be at most {self.MAX_SIDE}")

    def __str__(self) -> str:
        return f"{self.width}x{self.height}"


def view_size_setting(default: Any, **declared: Any) -> Any:
    """``--view-size``, declared once for every command that takes it: text ``WxH`` read by
    :meth:`ViewSize.parse`, checked by :meth:`ViewSize.check`."""
    return setting(default, "WIDTHxHEIGHT of the views.", parse=ViewSize.parse, metavar="WxH", **declared)


@dataclass(frozen=True)
class RenderOptions:
    """Settings of one render; defaults are the paper's (640x480 views, every valid greedy pick).
    Every field but ``threads`` is recorded in the view set's stamp."""

    poses: str = setting(
        "synthetic",
        "Scan poses (.sens or pose/) or the paper's 2700 synthetic candidates + greedy coverage.",
        flags=("--source", "--poses"),
        choices=POSE_SOURCES,
    )
    #: the paper's view size, ``--view-size WxH`` (predict renders what its weights record)
    width: int = view_size_setting(WIDTH, name="view_size", fills=("width", "height"))
    height: int = HEIGHT
    intrinsics: str = setting(
        "depth",
        "Which scan camera's intrinsics to use (rescaled to the image size): from the .sens, else "
        "intrinsic/intrinsic_<camera>.txt or the scene folder's intrinsic_<camera>.txt, else <scene>.txt.",
        choices=INTRINSICS,
    )
    frame_skip: int = setting(20, "SfM: use every N-th frame.", min=1)
    shading: str = setting(
        "smooth",
        "smooth: barycentric vertex colours; flat: mean face colour (the reference renderer); "
        "a textured mesh is coloured from its texture either way.",
        choices=SHADINGS,
    )
    max_views: int | None = setting(None, "Synthetic: keep at most N views (greedy order).", min=1)
    coverage: float | None = setting(
        None, "Synthetic: stop once the views see this fraction of vertices.", above=0, max=1
    )
    score_scale: int = setting(4, "Synthetic: score candidates at 1/N of the image size.", min=1)
    jpeg_quality: int = setting(95, "JPEG quality of the colour images.", min=1, max=100)
    threads: int = setting(0, "Ray-casting threads (0 = all).", min=0)  # does not change the views

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
        self.view_size.check()
        if self.poses == "sfm" and (self.max_views is not None or self.coverage is not None):
            raise OptionError(
                "--max-views",
                "--max-views and --coverage select synthetic views; SfM renders every frame kept",
            )

    @property
    def view_size(self) -> ViewSize:
        return ViewSize(self.width, self.height)

    def stamp_settings(self) -> dict[str, Any]:
        """The settings that change the views (what the stamp and point weights record)."""
        settings = asdict(self)
        del settings["threads"]
        return settings

    @classmethod
    def from_stamp_settings(cls, settings: dict[str, Any]) -> RenderOptions:
        """The options a recorded :meth:`stamp_settings` names (keys it does not know ignored)."""
        known = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in settings.items() if k in known})
