"""ScanNet ``.sens`` files (version 4): header, per-frame pose, JPEG colour and zlib depth.

Reading is lazy: opening scans only the 96-byte frame headers (seeking over the image blobs), and
each frame's images are read and decoded on request.
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jpseg.errors import InputError
from jpseg.io.atomic import atomic_path

COLOR_COMPRESSION = {-1: "unknown", 0: "raw", 1: "png", 2: "jpeg"}
DEPTH_COMPRESSION = {-1: "unknown", 0: "raw_ushort", 1: "zlib_ushort", 2: "occi_ushort"}
_FRAME_HEAD = struct.Struct("<16f4Q")  # camera_to_world, colour/depth timestamps, blob sizes


@dataclass
class SensHeader:
    sensor_name: str
    intrinsic_color: np.ndarray
    extrinsic_color: np.ndarray
    intrinsic_depth: np.ndarray
    extrinsic_depth: np.ndarray
    color_compression: str
    depth_compression: str
    color_width: int
    color_height: int
    depth_width: int
    depth_height: int
    depth_shift: float
    num_frames: int


@dataclass
class SensFrame:
    """One RGB-D frame; ``color_data`` / ``depth_data`` are the stored (compressed) blobs."""

    camera_to_world: np.ndarray
    timestamp_color: int
    timestamp_depth: int
    color_data: bytes
    depth_data: bytes

    @property
    def pose_valid(self) -> bool:
        return bool(np.isfinite(self.camera_to_world).all())


class SensFile:
    """A ``.sens`` file opened for lazy frame-by-frame reading."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not self.path.is_file():
            raise InputError("no such .sens file", self.path)
        self._size = self.path.stat().st_size
        with open(self.path, "rb") as fh:
            self.header = self._read_header(fh)
            self._offsets = []
            for i in range(self.header.num_frames):
                pos = fh.tell()
                head = fh.read(_FRAME_HEAD.size)
                if len(head) < _FRAME_HEAD.size:
                    raise InputError(f"truncated: frame {i} of {self.header.num_frames} missing", self.path)
                c_size, d_size = _FRAME_HEAD.unpack(head)[18:20]
                if fh.tell() + c_size + d_size > self._size:
                    raise InputError(f"truncated: frame {i} data runs past the end of the file", self.path)
                self._offsets.append(pos)
                fh.seek(c_size + d_size, 1)

    def _read_header(self, fh) -> SensHeader:
        def take(fmt: str):
            size = struct.calcsize(fmt)
            buf = fh.read(size)
            if len(buf) < size:
                raise InputError("truncated .sens header", self.path)
            return struct.unpack(fmt, buf)

        (version,) = take("<I")
        if version != 4:
            raise InputError(f".sens version {version}, only version 4 is supported", self.path)
        (name_len,) = take("<Q")
        if name_len > 1 << 16:
            raise InputError("corrupt .sens header (sensor name length)", self.path)
        name = fh.read(name_len).decode("utf-8", "replace")
        mats = [np.array(take("<16f"), dtype=np.float32).reshape(4, 4) for _ in range(4)]
        c_comp, d_comp = take("<ii")
        cw, ch, dw, dh = take("<4I")
        (shift,) = take("<f")
        (frames,) = take("<Q")
        return SensHeader(
            name,
            *mats,
            COLOR_COMPRESSION.get(c_comp, "unknown"),
            DEPTH_COMPRESSION.get(d_comp, "unknown"),
            cw,
            ch,
            dw,
            dh,
            shift,
            frames,
        )

    def __len__(self) -> int:
        return self.header.num_frames

    def poses(self) -> np.ndarray:
        """All camera-to-world poses, (K, 4, 4) float32, reading only the frame headers."""
        out = np.empty((len(self), 4, 4), dtype=np.float32)
        with open(self.path, "rb") as fh:
            for i, pos in enumerate(self._offsets):
                fh.seek(pos)
                out[i] = np.array(_FRAME_HEAD.unpack(fh.read(_FRAME_HEAD.size))[:16]).reshape(4, 4)
        return out

    def frame(self, index: int) -> SensFrame:
        with open(self.path, "rb") as fh:
            fh.seek(self._offsets[index])
            vals = _FRAME_HEAD.unpack(fh.read(_FRAME_HEAD.size))
            color = fh.read(vals[18])
            depth = fh.read(vals[19])
        return SensFrame(
            np.array(vals[:16], dtype=np.float32).reshape(4, 4), vals[16], vals[17], color, depth
        )

    def color(self, frame: SensFrame) -> np.ndarray:
        """Decode a frame's colour image to (H, W, 3) uint8 RGB."""
        h, w = self.header.color_height, self.header.color_width
        if self.header.color_compression == "raw":
            return np.frombuffer(frame.color_data, np.uint8).reshape(h, w, 3)
        if self.header.color_compression not in ("jpeg", "png"):
            raise InputError(
                f"colour compression {self.header.color_compression!r} is not supported", self.path
            )
        import cv2

        img = cv2.imdecode(np.frombuffer(frame.color_data, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise InputError("a colour frame does not decode", self.path)
        return img[:, :, ::-1].copy()

    def depth(self, frame: SensFrame) -> np.ndarray:
        """Decode a frame's depth to (H, W) uint16 (divide by ``depth_shift`` for metres)."""
        h, w = self.header.depth_height, self.header.depth_width
        comp = self.header.depth_compression
        if comp == "zlib_ushort":
            try:
                raw = zlib.decompress(frame.depth_data)
            except zlib.error:
                raise InputError("a depth frame does not inflate (corrupt zlib data)", self.path) from None
        elif comp == "raw_ushort":
            raw = frame.depth_data
        else:
            raise InputError(f"depth compression {comp!r} is not supported", self.path)
        if len(raw) != h * w * 2:
            raise InputError(f"depth frame holds {len(raw)} bytes, expected {h * w * 2}", self.path)
        return np.frombuffer(raw, dtype="<u2").reshape(h, w)


def write_sens(path: str | Path, header: SensHeader, frames: list[SensFrame] | tuple[SensFrame, ...]) -> None:
    """Write a version-4 ``.sens`` file (atomically) with an empty IMU block."""
    c_code = {v: k for k, v in COLOR_COMPRESSION.items()}[header.color_compression]
    d_code = {v: k for k, v in DEPTH_COMPRESSION.items()}[header.depth_compression]
    name = header.sensor_name.encode("utf-8")
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        fh.write(struct.pack("<IQ", 4, len(name)) + name)
        for m in (
            header.intrinsic_color,
            header.extrinsic_color,
            header.intrinsic_depth,
            header.extrinsic_depth,
        ):
            fh.write(np.asarray(m, "<f4").reshape(16).tobytes())
        fh.write(
            struct.pack(
                "<ii4IfQ",
                c_code,
                d_code,
                header.color_width,
                header.color_height,
                header.depth_width,
                header.depth_height,
                header.depth_shift,
                len(frames),
            )
        )
        for f in frames:
            fh.write(np.asarray(f.camera_to_world, "<f4").reshape(16).tobytes())
            fh.write(
                struct.pack("<4Q", f.timestamp_color, f.timestamp_depth, len(f.color_data), len(f.depth_data))
            )
            fh.write(f.color_data)
            fh.write(f.depth_data)
        fh.write(struct.pack("<Q", 0))


def encode_depth(depth_mm: np.ndarray) -> bytes:
    """uint16 millimetres -> a zlib_ushort blob."""
    return zlib.compress(np.ascontiguousarray(depth_mm, dtype="<u2").tobytes())


def encode_color(rgb: np.ndarray, quality: int = 90) -> bytes:
    """(H, W, 3) uint8 RGB -> a JPEG blob."""
    import cv2

    ok, buf = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("JPEG encoding failed")
    return buf.tobytes()
