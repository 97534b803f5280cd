"""The RGB-D stream of a generated scan: colour and depth of the modelled room through the scan's
sensor model (:class:`jpseg.synth.scan.Sensor`), from the true poses, into a ScanNet ``.sens``
file (JPEG colour at 1296x968, zlib depth in millimetres at 640x480) that records the estimated
poses the mesh was fused with, as ScanNet's do.

Frames whose tracking was lost keep their -inf pose, but their images are rendered from the last
pose that was tracked, as the sensor kept recording while the reconstruction had lost it.
Frames are rendered one at a time while the file is written, so memory stays small.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from jpseg.io.sens import SensFrame, SensHeader, encode_color, encode_depth, write_sens
from jpseg.progress import NULL, Reporter
from jpseg.render.images import depth_mm
from jpseg.synth.scan import COLOR_INTRINSIC, COLOR_SIZE, DEPTH_INTRINSIC, DEPTH_SIZE
from jpseg.synth.scene import SynthScene

FRAME_INTERVAL_US = 33_333  # 30 Hz


class _RenderedFrames(Sequence):
    """The frames of a scan, rendered on access (``write_sens`` reads them in order, once)."""

    def __init__(self, scene: SynthScene, advance) -> None:
        self.scene = scene
        self.sensor = scene.sensor()
        valid = np.isfinite(scene.poses).all(axis=(1, 2))
        if not valid.any():
            raise ValueError("a trajectory without any tracked pose cannot be rendered")
        last = np.maximum.accumulate(np.where(valid, np.arange(len(valid)), -1))
        self.source = np.where(last >= 0, last, int(np.argmax(valid)))
        self.advance = advance

    def __len__(self) -> int:
        return len(self.scene.poses)

    def __getitem__(self, i: int) -> SensFrame:
        if not 0 <= i < len(self):
            raise IndexError(i)
        pose = self.scene.room.poses[self.source[i]]
        caster, k = self.sensor.caster, DEPTH_INTRINSIC[:3, :3]
        color = self.sensor.color(caster.cast(COLOR_INTRINSIC[:3, :3], pose, *COLOR_SIZE), i)
        depth = depth_mm(self.sensor.depth(caster.cast(k, pose, *DEPTH_SIZE), pose, i, k))
        stamp = i * FRAME_INTERVAL_US
        self.advance(1)
        return SensFrame(self.scene.poses[i], stamp, stamp, encode_color(color), encode_depth(depth))


def sens_header(num_frames: int) -> SensHeader:
    """The header of a generated scan's ``.sens`` (identity extrinsics: colour and depth coincide)."""
    return SensHeader(
        "StructureSensor",
        COLOR_INTRINSIC,
        np.eye(4),
        DEPTH_INTRINSIC,
        np.eye(4),
        "jpeg",
        "zlib_ushort",
        COLOR_SIZE[0],
        COLOR_SIZE[1],
        DEPTH_SIZE[0],
        DEPTH_SIZE[1],
        1000.0,
        num_frames,
    )


def write_scene_sens(path: Path, scene: SynthScene, reporter: Reporter = NULL) -> None:
    """Render the scan's frames and write them as ``path`` (atomically)."""
    with reporter.task(f"{scene.scene_id}.sens", total=len(scene.poses)) as advance:
        write_sens(path, sens_header(len(scene.poses)), _RenderedFrames(scene, advance))
