"""View images from ray hits: colour, nyu40 label and depth, and their encoding to files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jpseg.io.atomic import write_bytes
from jpseg.render.raycast import Hits

SHADINGS = ("smooth", "flat")
#: Colour of a mesh that has no vertex colours (before headlight shading).
GREY = 160


@dataclass
class ViewImages:
    color: np.ndarray  # (H, W, 3) uint8 RGB, black where nothing is hit
    depth: np.ndarray  # (H, W) uint16 millimetres, 0 where nothing is hit
    label: np.ndarray | None  # (H, W) uint8 nyu40 ids, 0 where nothing is hit or unannotated


class Shader:
    """Turns the hits of one mesh into images.

    ``smooth`` interpolates vertex colours with the barycentric weights; ``flat`` gives each face
    the integer mean of its vertex colours (the reference renderer). A mesh without colours is grey,
    lit by a light at the camera. The label of a pixel is the nyu40 id of the hit face's vertex
    with the largest weight.
    """

    def __init__(self, faces: np.ndarray, colors: np.ndarray | None, labels: np.ndarray | None = None,
                 shading: str = "smooth"):  # fmt: skip
        if shading not in SHADINGS:
            raise ValueError(f"shading must be one of {SHADINGS}, got {shading!r}")
        self.faces = np.asarray(faces, dtype=np.int64)
        self.shading = shading
        self.colors = None if colors is None else np.asarray(colors, dtype=np.float32)
        self.face_colors = None
        if self.colors is not None and shading == "flat":
            self.face_colors = (np.asarray(colors, np.int64)[self.faces].sum(axis=1) // 3).astype(np.uint8)
        self.labels = None
        if labels is not None:  # ids outside nyu40's 0..40 (known ScanNet defects) count as unannotated
            labels = np.asarray(labels)
            self.labels = np.where((labels >= 0) & (labels <= 40), labels, 0).astype(np.uint8)

    def shade(self, hits: Hits, directions: np.ndarray | None = None) -> ViewImages:
        """Images of one view; ``directions`` (H, W, 3) are needed only for a colourless mesh."""
        shape = hits.triangle.shape
        hit = hits.hit.ravel()
        tri = hits.triangle.ravel()[hit]
        weights = hits.bary.reshape(-1, 3)[hit]
        corners = self.faces[tri]
        color = np.zeros((hit.size, 3), dtype=np.uint8)
        if self.face_colors is not None:
            color[hit] = self.face_colors[tri]
        elif self.colors is not None:
            c = self.colors
            mixed = (
                c[corners[:, 0]] * weights[:, 0:1]
                + c[corners[:, 1]] * weights[:, 1:2]
                + c[corners[:, 2]] * weights[:, 2:3]
            )
            color[hit] = np.clip(mixed + 0.5, 0, 255).astype(np.uint8)
        else:
            if directions is None:
                raise ValueError("a mesh without colours needs the ray directions to be lit")
            color[hit] = headlight(hits.normal.reshape(-1, 3)[hit], directions.reshape(-1, 3)[hit], GREY)
        label = None
        if self.labels is not None:
            label = np.zeros(hit.size, dtype=np.uint8)
            nearest = corners[np.arange(len(tri)), weights.argmax(axis=1)]
            label[hit] = self.labels[nearest]
            label = label.reshape(shape)
        return ViewImages(color.reshape(*shape, 3), depth_mm(hits.depth), label)


def headlight(normals: np.ndarray, directions: np.ndarray, base: np.ndarray | int) -> np.ndarray:
    """Colours ``base`` lit by a light at the camera: 0.35 + 0.65 |cos(normal, ray)|, as uint8."""
    cos = np.abs(np.einsum("ij,ij->i", normals, directions)) / np.maximum(
        np.linalg.norm(directions, axis=1), 1e-12
    )
    lit = np.asarray(base, dtype=np.float32) * (0.35 + 0.65 * cos)[:, None]
    return np.clip(lit + 0.5, 0, 255).astype(np.uint8)


def depth_mm(depth: np.ndarray) -> np.ndarray:
    """Metres (inf on a miss) to uint16 millimetres (0 on a miss, saturating at 65.535 m)."""
    mm = np.where(np.isfinite(depth), depth * 1000.0 + 0.5, 0.0)
    return np.clip(mm, 0, 65535).astype(np.uint16)


def write_png(path: Path, image: np.ndarray) -> None:
    """Write a uint8 (grey or RGB) or uint16 (grey) PNG atomically."""
    if image.ndim == 3:
        image = image[:, :, ::-1]
    ok, data = cv2.imencode(".png", np.ascontiguousarray(image), [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise OSError(f"PNG encoding failed for {path}")
    write_bytes(path, data.tobytes())


def write_jpeg(path: Path, rgb: np.ndarray, quality: int = 95) -> None:
    """Write an RGB image as JPEG atomically."""
    ok, data = cv2.imencode(
        ".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, quality]
    )
    if not ok:
        raise OSError(f"JPEG encoding failed for {path}")
    write_bytes(path, data.tobytes())
