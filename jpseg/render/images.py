"""View images from ray hits: colour, nyu40 label and depth, and their encoding to files."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from jpseg.compiled import kernel
from jpseg.io.atomic import write_bytes
from jpseg.io.mesh import Texture
from jpseg.render.options import SHADINGS
from jpseg.render.raycast import Hits

MIXED = 255  # face-label marker: the corners' labels differ (nyu40 ids stop at 40)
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
    the integer mean of its vertex colours (the reference renderer). A textured mesh is coloured
    from its texture instead, whatever the shading: each pixel samples the image (bilinear,
    clamped at the edges, repeating past 0..1) at the hit point's UV, the corners' UVs weighted
    by the barycentrics.
    A mesh without colours or texture is grey, lit by a light at the camera. The label of a pixel
    is the nyu40 id of the hit face's vertex with the largest weight (ties to the lower corner).
    Per-mesh tables are built once; per view, one compiled pass over the pixels gives the labels
    and smooth colours, another the texture's (flat and lit colours are gathers).
    """

    def __init__(
        self,
        faces: np.ndarray,
        colors: np.ndarray | None,
        labels: np.ndarray | None = None,
        shading: str = "smooth",
        texture: Texture | None = None,
    ):
        if shading not in SHADINGS:
            raise ValueError(f"shading must be one of {SHADINGS}, got {shading!r}")
        faces = np.asarray(faces, dtype=np.int64)
        self.shading = shading
        self.faces = faces.astype(np.int32)
        self.colors = None  # smooth: (N, 3) float32 vertex colours
        self.face_colors = None  # flat: (F, 3) uint8
        self.texture = texture
        if texture is not None:
            if texture.uv.shape != (len(faces), 3, 2):
                raise ValueError(f"texture coordinates {texture.uv.shape} for {len(faces)} faces")
        elif colors is not None and shading == "smooth":
            self.colors = np.asarray(colors, dtype=np.float32)
        elif colors is not None:  # a black row after the last face: a miss (-1) wraps onto it
            mean = (np.asarray(colors, np.int64)[faces].sum(axis=1) // 3).astype(np.uint8)
            self.face_colors = np.concatenate([mean, np.zeros((1, 3), np.uint8)])
        self.corner_labels = None  # (F * 3,) uint8 nyu40 ids of the corners
        self.face_labels = None  # (F + 1,) the corners' common id, MIXED where they differ, 0 for misses
        if labels is not None:  # ids outside nyu40's 0..40 (known ScanNet defects) count as unannotated
            labels = np.asarray(labels)
            valid = np.where((labels >= 0) & (labels <= 40), labels, 0).astype(np.uint8)
            corners = valid[faces]
            self.corner_labels = corners.ravel()
            same = (corners[:, 0] == corners[:, 1]) & (corners[:, 1] == corners[:, 2])
            self.face_labels = np.append(np.where(same, corners[:, 0], MIXED).astype(np.uint8), np.uint8(0))

    def shade(self, hits: Hits, directions: np.ndarray | None = None) -> ViewImages:
        """Images of one view; ``directions`` (H, W, 3) are needed only for a colourless mesh.

        Misses have triangle -1 and zero weights: gathered with ``mode="wrap"`` they land on the
        tables' trailing zero rows (or get zero weights), so they come out black / 0 unmasked.
        """
        shape = hits.triangle.shape
        tri = hits.triangle.ravel()
        n = len(tri)
        bary = np.ascontiguousarray(hits.bary.reshape(-1, 3), np.float32)
        if self.texture is not None:
            color = np.empty((n, 3), np.uint8)
            _sample_texture(tri, bary, self.texture.uv, self.texture.image, color)
        elif self.colors is not None:  # filled by the compiled pass below
            color = np.empty((n, 3), np.uint8)
        elif self.face_colors is not None:
            color = np.take(self.face_colors, tri, axis=0, mode="wrap")
        else:
            if directions is None:
                raise ValueError("a mesh without colours needs the ray directions to be lit")
            lit = headlight(hits.normal.reshape(-1, 3), directions.reshape(-1, 3), GREY)
            color = lit * (tri >= 0)[:, None]
        labelled = self.face_labels is not None
        label = np.empty(n, np.uint8)
        smooth = self.colors is not None
        _shade_pixels(
            tri,
            bary,
            self.faces,
            smooth,
            self.colors if smooth else _NO_COLORS,
            labelled,
            self.face_labels if labelled else _NO_LABELS,
            self.corner_labels if labelled else _NO_LABELS,
            color,
            label,
        )
        return ViewImages(
            color.reshape(*shape, 3), depth_mm(hits.depth), label.reshape(shape) if labelled else None
        )


_NO_LABELS = np.zeros(1, np.uint8)  # (typed stand-ins where a mesh has no labels or colours)
_NO_COLORS = np.zeros((1, 3), np.float32)


@kernel()
def _shade_pixels(tri, w, faces, smooth, colors, labelled, face_labels, corner_labels, color, label) -> None:
    """Per pixel, in one pass: with ``smooth``, the weights' float32 sum of the corner ``colors``
    (+ 0.5, capped at 255, truncated); with ``labelled``, the face's label (the largest weight's
    corner where the corners differ, ties to the first). Misses (-1) are 0."""
    for i in range(len(tri)):
        t = tri[i]
        if t < 0:
            if smooth:
                color[i, 0] = color[i, 1] = color[i, 2] = 0
            label[i] = 0
            continue
        w0, w1, w2 = w[i, 0], w[i, 1], w[i, 2]
        if smooth:
            a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
            for ch in range(3):
                v = w0 * colors[a, ch] + w1 * colors[b, ch] + w2 * colors[c, ch] + np.float32(0.5)
                color[i, ch] = np.uint8(min(v, np.float32(255.0)))
        if labelled:
            f = face_labels[t]
            if f == MIXED:
                k = 0 if w0 >= w1 and w0 >= w2 else (1 if w1 >= w2 else 2)
                f = corner_labels[3 * t + k]
            label[i] = f


@kernel()
def _sample_texture(tri, w, uv, image, color) -> None:
    """Per pixel: the texture ``image`` sampled bilinearly (texel centres at half-integers; the
    coordinates repeat past 0..1, the filter clamps at the image's edges, so an atlas chart at the
    border takes nothing from the opposite side) at the weights' sum of the hit face's corner
    ``uv`` (v up: v = 1 is row 0), + 0.5 and truncated; misses (-1) are 0."""
    h, wd = image.shape[0], image.shape[1]
    for i in range(len(tri)):
        t = tri[i]
        if t < 0:
            color[i, 0] = color[i, 1] = color[i, 2] = 0
            continue
        u = w[i, 0] * uv[t, 0, 0] + w[i, 1] * uv[t, 1, 0] + w[i, 2] * uv[t, 2, 0]
        v = w[i, 0] * uv[t, 0, 1] + w[i, 1] * uv[t, 1, 1] + w[i, 2] * uv[t, 2, 1]
        x = (u - np.floor(u)) * wd - np.float32(0.5)
        y = (np.float32(1.0) - (v - np.floor(v))) * h - np.float32(0.5)
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = x - x0, y - y0
        xa, ya = max(int(x0), 0), max(int(y0), 0)
        xb, yb = min(int(x0) + 1, wd - 1), min(int(y0) + 1, h - 1)
        for ch in range(3):
            top = (1 - fx) * image[ya, xa, ch] + fx * image[ya, xb, ch]
            bottom = (1 - fx) * image[yb, xa, ch] + fx * image[yb, xb, ch]
            value = (1 - fy) * top + fy * bottom + np.float32(0.5)
            color[i, ch] = np.uint8(min(value, np.float32(255.0)))


def headlight(normals: np.ndarray, directions: np.ndarray, base: np.ndarray | int) -> np.ndarray:
    """Colours ``base`` lit by a light at the camera: 0.35 + 0.65 |cos(normal, ray)|, as uint8."""
    cos = np.abs(np.einsum("ij,ij->i", normals, directions)) / np.maximum(
        np.linalg.norm(directions, axis=1), 1e-12
    )
    lit = np.broadcast_to(np.asarray(base, dtype=np.float32), normals.shape) * (0.35 + 0.65 * cos)[:, None]
    return np.clip(lit + 0.5, 0, 255).astype(np.uint8)


def depth_mm(depth: np.ndarray) -> np.ndarray:
    """Metres (inf on a miss) to uint16 millimetres (0 on a miss, saturating at 65.535 m)."""
    mm = np.asarray(depth, dtype=np.float32) * 1000.0
    mm[~np.isfinite(mm)] = 0.0
    mm += 0.5
    return np.minimum(mm, 65535.0, out=mm).astype(np.uint16)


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
