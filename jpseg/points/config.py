"""The joint network's shape (presets, the paper's Table 3 rows) and how training samples are cut,
light to import (the CLI builds its options from them without loading torch)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from typing import Any

from jpseg.classes import NUM_CLASSES
from jpseg.options import check_settings, setting
from jpseg.points.settings import WindowSettings


@dataclass(frozen=True)
class LevelConfig:
    """One set-abstraction level: FPS centres, ball radius (m), group size, MLP widths."""

    npoint: int
    radius: float
    nsample: int
    mlp: tuple[int, ...]


def _levels(*rows: tuple) -> tuple[LevelConfig, ...]:
    return tuple(LevelConfig(n, r, k, tuple(m)) for n, r, k, m in rows)


#: The paper's text (section 3.2).
PAPER_LOCAL = _levels(
    (1024, 0.1, 32, (128, 128)),
    (256, 0.2, 32, (256, 256)),
    (64, 0.4, 32, (512, 512)),
    (16, 0.8, 32, (512, 512, 726)),
)
PAPER_SCENE = _levels(
    (4096, 0.4, 32, (128, 128)),
    (1024, 0.8, 32, (256, 256)),
    (256, 1.2, 32, (512, 512)),
    (128, 1.6, 32, (512, 512, 726)),
)


@dataclass(frozen=True)
class JointNetConfig:
    """Everything that fixes the network's shape; defaults are the paper's numbers."""

    preset: str = "paper"
    num_points: int = 8192  # points per sub-volume window
    scene_points: int = 16384  # points of the scene sample
    local_levels: tuple[LevelConfig, ...] = PAPER_LOCAL
    scene_levels: tuple[LevelConfig, ...] = PAPER_SCENE
    decoder_mlp: tuple[int, ...] = (256, 256)
    head_channels: int = 256
    dropout: float = 0.5
    use_normals: bool = True
    use_scene: bool = True  # "global context": the scene encoder and its decoder inputs
    use_image_features: bool = True
    image_feature_dim: int = 256
    num_classes: int = NUM_CLASSES

    @property
    def in_channels(self) -> int:
        """Per-point input feature channels (normals, then image features)."""
        return 3 * self.use_normals + self.image_feature_dim * self.use_image_features

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> JointNetConfig:
        d = dict(d)
        for key in ("local_levels", "scene_levels"):
            if key in d:
                d[key] = tuple(
                    LevelConfig(x["npoint"], x["radius"], x["nsample"], tuple(x["mlp"])) for x in d[key]
                )
        if "decoder_mlp" in d:
            d["decoder_mlp"] = tuple(d["decoder_mlp"])
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown network settings: {', '.join(sorted(unknown))}")
        return cls(**d)


def _widen_last(levels: tuple[LevelConfig, ...], first: tuple[int, ...], last: tuple[int, ...]):
    out = list(levels)
    out[0] = replace(out[0], mlp=first)
    out[-1] = replace(out[-1], mlp=last)
    return tuple(out)


#: Named presets. ``paper``: the text. ``original``: the authors' code (SA1 (256, 256), SA4
#: (512, 726, 726); about 5.17 M parameters). ``lite``: for CPU training: half the
#: points per window and scene (4096 / 8192, with the FPS counts halved so every level keeps the
#: paper's sampling ratio), the same radii and group sizes, and every MLP a quarter as wide
#: (decoder 64, head 64). Compute scales with points × width²: 1.2 GFLOP per window and scene sample
#: against the paper's 29, and the scene encoder still covers the whole room.
PRESETS: dict[str, JointNetConfig] = {
    "paper": JointNetConfig(),
    "original": JointNetConfig(
        preset="original",
        local_levels=_widen_last(PAPER_LOCAL, (256, 256), (512, 726, 726)),
        scene_levels=_widen_last(PAPER_SCENE, (256, 256), (512, 726, 726)),
    ),
    "lite": JointNetConfig(
        preset="lite",
        num_points=4096,
        scene_points=8192,
        local_levels=_levels(
            (512, 0.1, 32, (32, 32)),
            (128, 0.2, 32, (64, 64)),
            (32, 0.4, 32, (128, 128)),
            (8, 0.8, 32, (128, 128, 182)),
        ),
        scene_levels=_levels(
            (2048, 0.4, 32, (32, 32)),
            (512, 0.8, 32, (64, 64)),
            (128, 1.2, 32, (128, 128)),
            (64, 1.6, 32, (128, 128, 182)),
        ),
        decoder_mlp=(64, 64),
        head_channels=64,
    ),
}

#: The paper's Table 3 rows as feature switches (normals, scene encoder, image features): ``xyz``
#: ($xyz$, PointNet++), ``xyz+gc`` (+ global context, no normals), ``normal`` ($xyz$ + n),
#: ``global`` ($xyz$ + n + gc), ``xyz+n+d`` (+ image features, no scene encoder) and ``full``
#: ($xyz$ + n + d + gc). The two rows missing before keep the paper's names.
ABLATIONS: dict[str, dict[str, bool]] = {
    "xyz": {"use_normals": False, "use_scene": False, "use_image_features": False},
    "xyz+gc": {"use_normals": False, "use_scene": True, "use_image_features": False},
    "normal": {"use_normals": True, "use_scene": False, "use_image_features": False},
    "global": {"use_normals": True, "use_scene": True, "use_image_features": False},
    "xyz+n+d": {"use_normals": True, "use_scene": False, "use_image_features": True},
    "full": {"use_normals": True, "use_scene": True, "use_image_features": True},
}


def preset(name: str, ablation: str | None = None, **overrides: Any) -> JointNetConfig:
    """A preset's config, optionally with a Table 3 ``ablation`` row and field overrides."""
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r} (choose from {', '.join(PRESETS)})")
    cfg = PRESETS[name]
    if ablation is not None:
        if ablation not in ABLATIONS:
            raise ValueError(f"unknown ablation {ablation!r} (choose from {', '.join(ABLATIONS)})")
        cfg = replace(cfg, **ABLATIONS[ablation])
    return replace(cfg, **overrides)


@dataclass(frozen=True)
class SampleConfig:
    """How training samples are cut (defaults: the authors' code)."""

    block: float = WindowSettings.window  # core window side in x and y (m), predict's window
    margin: float = WindowSettings.margin  # context margin around the core (zero loss weight)
    min_annotated: float = 0.7  # required share of annotated core points among the box's points
    tries: int = 10
    max_dropout: float = 0.875  # input dropout ratio ~ U[0, max_dropout); 0 disables
    feature_dropout: float = setting(
        0.0,
        "Share of training samples whose image features are zeroed (window and scene sample, as if no "
        "view had seen them), so that the network also learns to label from geometry alone.",
        min=0,
        max=1,
    )
    rotate: bool = True  # random rotation of the whole scene about z

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
