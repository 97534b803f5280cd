"""The .sens reader reads back, byte for byte, a file written in the documented layout."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from jpseg.errors import InputError
from jpseg.io.sens import SensFile, SensFrame, SensHeader, encode_color, encode_depth, write_sens


def make_file(path, frames=3):
    rng = np.random.default_rng(0)
    k_color = np.array(
        [[1170.19, 0, 647.75, 0], [0, 1170.19, 483.75, 0], [0, 0, 1, 0], [0, 0, 0, 1]], np.float32
    )
    k_depth = np.array([[577.87, 0, 319.5, 0], [0, 577.87, 239.5, 0], [0, 0, 1, 0], [0, 0, 0, 1]], np.float32)
    header = SensHeader(
        "StructureSensor",
        k_color,
        np.eye(4, dtype=np.float32),
        k_depth,
        np.eye(4, dtype=np.float32),
        "jpeg",
        "zlib_ushort",
        32,
        24,
        16,
        12,
        1000.0,
        frames,
    )
    out = []
    for i in range(frames):
        pose = np.eye(4, dtype=np.float32)
        pose[:3, 3] = rng.normal(size=3)
        if i == 1:
            pose[:] = -np.inf
        color = np.full((24, 32, 3), 40 * i, np.uint8)
        depth = rng.integers(0, 5000, (12, 16)).astype(np.uint16)
        out.append(
            (SensFrame(pose, 1000 * i, 1000 * i + 1, encode_color(color), encode_depth(depth)), color, depth)
        )
    write_sens(path, header, [f for f, _, _ in out])
    return header, out


def test_round_trip(tmp_path):
    header, frames = make_file(tmp_path / "s.sens")
    sens = SensFile(tmp_path / "s.sens")
    assert sens.header.sensor_name == "StructureSensor" and len(sens) == 3
    assert np.array_equal(sens.header.intrinsic_depth, header.intrinsic_depth)
    assert np.array_equal(sens.header.intrinsic_color, header.intrinsic_color)
    assert (sens.header.color_width, sens.header.depth_height, sens.header.depth_shift) == (32, 12, 1000.0)
    poses = sens.poses()
    for i, (frame, color, depth) in enumerate(frames):
        got = sens.frame(i)
        assert np.array_equal(poses[i], frame.camera_to_world)
        assert got.color_data == frame.color_data and got.depth_data == frame.depth_data
        assert (got.timestamp_color, got.timestamp_depth) == (1000 * i, 1000 * i + 1)
        assert np.array_equal(sens.depth(got), depth)
        assert np.abs(sens.color(got).astype(int) - color).max() <= 2  # JPEG of a flat image
        assert got.pose_valid == (i != 1)


def test_header_offsets_follow_the_documented_layout(tmp_path):
    make_file(tmp_path / "s.sens", frames=1)
    raw = (tmp_path / "s.sens").read_bytes()
    n = len("StructureSensor")
    assert struct.unpack_from("<IQ", raw, 0) == (4, n)
    assert struct.unpack_from("<f", raw, 12 + n + 128)[0] == pytest.approx(577.87)  # depth fx at 140+N
    assert struct.unpack_from("<ii4IfQ", raw, 268 + n) == (2, 1, 32, 24, 16, 12, 1000.0, 1)


def test_truncated_file(tmp_path):
    make_file(tmp_path / "s.sens")
    data = (tmp_path / "s.sens").read_bytes()
    (tmp_path / "t.sens").write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated"):
        SensFile(tmp_path / "t.sens")
    (tmp_path / "v.sens").write_bytes(struct.pack("<I", 3) + data[4:])
    with pytest.raises(InputError, match="version 3"):
        SensFile(tmp_path / "v.sens")
