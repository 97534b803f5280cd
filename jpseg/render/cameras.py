"""Cameras: intrinsics of a scan, SfM poses from a scan, and the paper's synthetic poses.

Poses are camera-to-world 4x4 in the mesh's *stored* frame (the frame of the PLY's vertices).
The camera looks along +z, +x right, +y down; pixel centres sit at integer image coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jpseg.errors import InputError
from jpseg.io.scannet import SceneRef, format_matrix, pose_is_valid, read_exported_poses, read_matrix
from jpseg.io.sens import SensFile
from jpseg.render.options import HEIGHT, WIDTH

#: ScanNet's usual depth intrinsics at 640x480, for meshes that come without a scan.
DEFAULT_INTRINSIC = np.array([[577.87, 0.0, 319.5], [0.0, 577.87, 239.5], [0.0, 0.0, 1.0]])
#: ScanNet's colour stream size, when a scan does not state it.
COLOR_SIZE = (1296, 968)

#: Synthetic camera model of the paper's section 6.3.
SYNTHETIC_HEIGHTS = (1.5, 2.0, 2.5)  # metres above the floor
SYNTHETIC_GRID = 10  # partitions of the scene's width and depth
SYNTHETIC_ATTITUDES = (-30.0, 0.0, 30.0)  # degrees; positive looks up
SYNTHETIC_AZIMUTHS = (0.0, 120.0, 240.0)  # degrees about +z; 0 looks along +y


@dataclass(frozen=True)
class Camera:
    """A pinhole camera at a render size; ``extrinsic`` is right-multiplied onto every scan pose
    (the scan's ``extrinsic_depth`` / ``extrinsic_color``, usually the identity)."""

    intrinsic: np.ndarray
    width: int
    height: int
    source: str
    extrinsic: np.ndarray | None = None


def scale_intrinsic(intrinsic: np.ndarray, size: tuple[int, int], new_size: tuple[int, int]) -> np.ndarray:
    """Intrinsics of the same camera at another image size (width, height).

    Pixel centres are at integer coordinates, so a pixel's centre ``c`` maps to ``(c + 0.5) s - 0.5``.
    """
    sx, sy = new_size[0] / size[0], new_size[1] / size[1]
    k = np.array(intrinsic, dtype=np.float64)[:3, :3].copy()
    k[0, 0], k[0, 1], k[0, 2] = k[0, 0] * sx, k[0, 1] * sx, (k[0, 2] + 0.5) * sx - 0.5
    k[1, 1], k[1, 2] = k[1, 1] * sy, (k[1, 2] + 0.5) * sy - 0.5
    return k


def stored_pose(pose: np.ndarray) -> np.ndarray:
    """The pose exactly as a ScanNet pose text file holds it (``%f``), so that images rendered from
    it match what a reader of ``pose/<name>.txt`` casts."""
    return np.array(format_matrix(pose).split(), dtype=np.float64).reshape(4, 4)


def _meta_size(meta: dict[str, str], kind: str, default: tuple[int, int]) -> tuple[int, int]:
    try:
        return int(meta[f"{kind}Width"]), int(meta[f"{kind}Height"])
    except (KeyError, ValueError):
        return default


def _meta_intrinsic(meta: dict[str, str], kind: str) -> np.ndarray | None:
    try:
        fx, fy, mx, my = (float(meta[f"{k}_{kind}"]) for k in ("fx", "fy", "mx", "my"))
    except (KeyError, ValueError):
        return None
    return np.array([[fx, 0.0, mx], [0.0, fy, my], [0.0, 0.0, 1.0]])


def exported_intrinsics(scene: SceneRef, use: str) -> tuple[Path, Path] | None:
    """The exported ``intrinsic_<use>.txt`` and the path of its ``extrinsic_<use>.txt`` (which may be
    missing): under ``intrinsic/`` as ScanNet's reader exports them, else in the scene folder itself
    as the authors' exporter writes them; None when neither holds one."""
    if scene.folder is None:
        return None
    for folder in (scene.folder / "intrinsic", scene.folder):
        if (folder / f"intrinsic_{use}.txt").is_file():
            return folder / f"intrinsic_{use}.txt", folder / f"extrinsic_{use}.txt"
    return None


def scan_camera(scene: SceneRef, use: str = "depth", width: int = WIDTH, height: int = HEIGHT) -> Camera:
    """The scan's depth (or colour) camera rescaled to ``width x height``.

    Looks in the ``.sens`` header, then the exported ``intrinsic_<use>.txt`` (+
    ``extrinsic_<use>.txt``; :func:`exported_intrinsics`), then the ``fx_<use>`` ... keys of
    ``<id>.txt``; a scene with none of them gets :data:`DEFAULT_INTRINSIC`.
    """
    if use not in ("depth", "color"):
        raise ValueError(f"use must be 'depth' or 'color', got {use!r}")
    default_size = (WIDTH, HEIGHT) if use == "depth" else COLOR_SIZE
    sens_path = scene.file(".sens")
    meta = scene.meta()
    if sens_path is not None:
        header = SensFile(sens_path).header
        k = getattr(header, f"intrinsic_{use}")
        size = (getattr(header, f"{use}_width"), getattr(header, f"{use}_height"))
        extrinsic = np.asarray(getattr(header, f"extrinsic_{use}"), dtype=np.float64)
        source = str(sens_path)
    elif (exported := exported_intrinsics(scene, use)) is not None:
        k_path, ext_path = exported
        k = read_matrix(k_path)
        size = _meta_size(meta, use, default_size)
        extrinsic = read_matrix(ext_path) if ext_path.is_file() else None
        source = str(k_path)
    elif _meta_intrinsic(meta, use) is not None:
        k, size, extrinsic = _meta_intrinsic(meta, use), _meta_size(meta, use, default_size), None
        source = str(scene.file(".txt"))
    else:
        k, size, extrinsic, source = DEFAULT_INTRINSIC, (WIDTH, HEIGHT), None, "default"
    k = np.asarray(k, dtype=np.float64)[:3, :3]
    if not np.isfinite(k).all() or k[0, 0] <= 0 or k[1, 1] <= 0 or min(size) <= 0:
        raise InputError(f"invalid {use} intrinsics {k.tolist()} at {size[0]}x{size[1]}", source)
    if extrinsic is not None and (not np.isfinite(extrinsic).all() or np.allclose(extrinsic, np.eye(4))):
        extrinsic = None
    return Camera(scale_intrinsic(k, size, (width, height)), width, height, source, extrinsic)


@dataclass(frozen=True)
class SfmPoses:
    """The scan poses to render: ``frames`` (frame indices) and their camera-to-world ``poses``."""

    frames: list[int]
    poses: np.ndarray
    scheduled: int  # frames on the --frame-skip schedule, valid or not
    invalid: int  # scheduled frames whose pose is -inf/NaN, skipped
    total_frames: int
    source: Path


def sfm_poses(scene: SceneRef, frame_skip: int = 20, camera: Camera | None = None) -> SfmPoses:
    """Every ``frame_skip``-th frame of the scan (``.sens``, else exported ``pose/``), skipping
    invalid poses; with ``camera.extrinsic`` right-multiplied."""
    if frame_skip < 1:
        raise InputError(f"--frame-skip must be at least 1, got {frame_skip}")
    sens_path = scene.file(".sens")
    if sens_path is not None:
        poses = SensFile(sens_path).poses().astype(np.float64)
        frames, source = list(range(len(poses))), sens_path
    elif scene.folder is not None and (scene.folder / "pose").is_dir():
        source = scene.folder / "pose"
        exported = read_exported_poses(source)
        frames = [i for i, _ in exported]
        poses = np.array([p for _, p in exported], dtype=np.float64).reshape(-1, 4, 4)
    else:
        where = scene.folder or scene.mesh_path
        raise InputError("no .sens file and no pose/ folder for SfM poses (try --source synthetic)", where)
    if not frames:
        raise InputError("the scan holds no poses", source)
    keep, next_frame = [], frames[0]
    for k, f in enumerate(frames):
        if f >= next_frame:
            keep.append(k)
            next_frame = f + frame_skip
    valid = [k for k in keep if pose_is_valid(poses[k])]
    chosen = poses[valid]
    if camera is not None and camera.extrinsic is not None:
        chosen = chosen @ camera.extrinsic
    return SfmPoses(
        [frames[k] for k in valid], chosen, len(keep), len(keep) - len(valid), len(frames), source
    )


def _rotation_x(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rotation_z(degrees: float) -> np.ndarray:
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def level_camera(azimuth: float, attitude: float) -> np.ndarray:
    """Camera-to-world rotation of a camera turned ``azimuth`` degrees about +z from looking along
    +y, tilted ``attitude`` degrees up, with its image rows horizontal."""
    return _rotation_z(azimuth) @ _rotation_x(attitude) @ _rotation_x(-90.0)


@dataclass(frozen=True)
class SyntheticPoses:
    """The 2700 candidate poses (stored frame) and, per pose, ``(height, ix, iy, attitude, azimuth)``."""

    poses: np.ndarray
    params: np.ndarray


def synthetic_poses(vertices: np.ndarray, alignment: np.ndarray | None = None) -> SyntheticPoses:
    """The paper's synthetic cameras (section 6.3), placed in the axis-aligned frame.

    The aligned scene's x/y extent is divided into exactly 10 x 10 cells; a camera sits at each
    cell centre at floor + 1.5, 2.0 and 2.5 m and takes 9 views (attitude -30, 0, +30 degrees x
    azimuth 0, 120, 240 degrees): 2700 poses, returned in the stored frame.
    """
    align = np.eye(4) if alignment is None else np.asarray(alignment, dtype=np.float64)
    pts = np.asarray(vertices, dtype=np.float64) @ align[:3, :3].T + align[:3, 3]
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    cells = (np.arange(SYNTHETIC_GRID) + 0.5) / SYNTHETIC_GRID
    xs, ys = lo[0] + cells * (hi[0] - lo[0]), lo[1] + cells * (hi[1] - lo[1])
    rotations = {(att, az): level_camera(az, att) for att in SYNTHETIC_ATTITUDES for az in SYNTHETIC_AZIMUTHS}
    poses, params = [], []
    for h in SYNTHETIC_HEIGHTS:
        for ix, x in enumerate(xs):
            for iy, y in enumerate(ys):
                for att in SYNTHETIC_ATTITUDES:
                    for az in SYNTHETIC_AZIMUTHS:
                        pose = np.eye(4)
                        pose[:3, :3] = rotations[att, az]
                        pose[:3, 3] = (x, y, lo[2] + h)
                        poses.append(pose)
                        params.append((h, ix, iy, att, az))
    aligned = np.array(poses)
    stored = np.linalg.inv(align) @ aligned
    return SyntheticPoses(stored, np.array(params, dtype=np.float64))


def look_at(
    eye: np.ndarray, target: np.ndarray, up: tuple[float, float, float] = (0.0, 0.0, 1.0)
) -> np.ndarray:
    """Camera-to-world pose at ``eye`` looking at ``target``, image up towards ``up``."""
    forward = np.asarray(target, np.float64) - np.asarray(eye, np.float64)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("look_at: view direction is parallel to up")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([right, down, forward], axis=1)
    pose[:3, 3] = eye
    return pose
