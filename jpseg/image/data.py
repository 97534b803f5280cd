"""Rendered colour + label images for the 2D network: loading, augmentation, batches.

Every view is decoded once and kept in memory at the network's base size (``image_size``, the
whole view resized to it), so an epoch costs no disk reads. Labels become train indices 0..19
with 255 ignored (nyu40 0 = no hit or unannotated, and classes outside the benchmark's 20).
Augmentation (training only, per image, from one numpy Generator so a seed reproduces it): random
scale then crop or pad back to the base size (padding is ignored), horizontal flip, colour jitter
(brightness, contrast, saturation) and the photometric changes a real camera and fusion bring, which
rendered views of generated rooms lack: exposure, white balance, saturation, blur, sensor noise and
JPEG re-encoding (``photometric`` scales their strength; 0 turns them off).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import torch

from jpseg.classes import IGNORE_INDEX, NUM_CLASSES, nyu40_to_index
from jpseg.errors import InputError
from jpseg.image.config import Augment
from jpseg.progress import NULL, Reporter


def read_color(path: Path) -> np.ndarray:
    """An RGB uint8 image (H, W, 3); InputError if it cannot be decoded or is a JPEG cut short
    (found before decoding: libjpeg would print its own warning and return a partly grey image)."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read colour image ({exc.strerror})", path) from None
    if data[:2] == b"\xff\xd8" and not data.rstrip(b"\x00").endswith(b"\xff\xd9"):
        raise InputError("truncated JPEG (no end-of-image marker)", path)
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise InputError("cannot read colour image", path)
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def read_label(path: Path) -> np.ndarray:
    """A uint8 nyu40 label image (H, W); InputError if it cannot be decoded or is not 8-bit."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.ndim != 2 or image.dtype != np.uint8:
        raise InputError("cannot read an 8-bit single-channel label image", path)
    return image


def resize_color(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """Resize RGB to ``size`` = (width, height) (area filter when shrinking)."""
    if (image.shape[1], image.shape[0]) == tuple(size):
        return image
    shrink = size[0] < image.shape[1]
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


class ImageSet:
    """Views held in memory at the base size: colours (N, H, W, 3) uint8, labels (N, H, W) indices."""

    def __init__(self, colors: np.ndarray, labels: np.ndarray):
        self.colors = colors
        self.labels = labels

    def __len__(self) -> int:
        return len(self.colors)

    @classmethod
    def load(
        cls,
        pairs: list[tuple[Path, Path]],
        size: tuple[int, int],
        reporter: Reporter = NULL,
        description: str = "loading views",
    ) -> ImageSet:
        """Decode (colour, label) image pairs and resize them to ``size`` = (width, height)."""
        w, h = size
        colors = np.empty((len(pairs), h, w, 3), dtype=np.uint8)
        labels = np.empty((len(pairs), h, w), dtype=np.uint8)
        with reporter.task(description, total=len(pairs)) as advance:
            for i, (color_path, label_path) in enumerate(pairs):
                colors[i] = resize_color(read_color(color_path), size)
                label = read_label(label_path)
                labels[i] = nyu40_to_index(cv2.resize(label, size, interpolation=cv2.INTER_NEAREST))
                advance()
        return cls(colors, labels)

    def class_counts(self) -> np.ndarray:
        """Pixels per train class (ignored pixels left out)."""
        lab = self.labels.reshape(-1)
        return np.bincount(lab[lab != IGNORE_INDEX], minlength=NUM_CLASSES)[:NUM_CLASSES]

    def sample(self, index: int, augment: Augment, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """One (colour, label) pair at the base size, augmented."""
        color, label = self.colors[index], self.labels[index]
        h, w = label.shape
        lo, hi = augment.scale
        if hi > lo or lo != 1.0:
            s = float(rng.uniform(lo, hi))
            sw, sh = max(1, round(w * s)), max(1, round(h * s))
            color = cv2.resize(color, (sw, sh), interpolation=cv2.INTER_LINEAR)
            label = cv2.resize(label, (sw, sh), interpolation=cv2.INTER_NEAREST)
            color, label = _crop_or_pad(color, label, w, h, rng)
        if augment.flip and rng.random() < 0.5:
            color, label = color[:, ::-1], label[:, ::-1]
        if augment.jitter > 0:
            color = _jitter(color, augment.jitter, rng)
        if augment.photometric > 0:
            color = photometric(color, augment.photometric, rng)
        return np.ascontiguousarray(color), np.ascontiguousarray(label)

    def batch(
        self, indices: np.ndarray, augment: Augment, rngs: list[np.random.Generator] | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """(images (B, 3, H, W) uint8, labels (B, H, W) int64) of the given views, sample ``b``
        augmented with ``rngs[b]`` (no augmentation randomness needed when ``rngs`` is None)."""
        if rngs is None:
            rngs = [np.random.default_rng(0)] * len(indices)
        pairs = [self.sample(int(i), augment, r) for i, r in zip(indices, rngs, strict=True)]
        colors = torch.from_numpy(np.stack([p[0] for p in pairs])).permute(0, 3, 1, 2)
        return colors.contiguous(), torch.from_numpy(np.stack([p[1] for p in pairs])).long()


def _crop_or_pad(
    color: np.ndarray, label: np.ndarray, w: int, h: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Back to (h, w): a random crop where larger, padding (colour 0, label ignored) where smaller."""
    sh, sw = label.shape
    out_c = np.zeros((h, w, 3), dtype=np.uint8)
    out_l = np.full((h, w), IGNORE_INDEX, dtype=np.uint8)
    y = int(rng.integers(0, sh - h + 1)) if sh > h else 0
    x = int(rng.integers(0, sw - w + 1)) if sw > w else 0
    oy = int(rng.integers(0, h - sh + 1)) if sh < h else 0
    ox = int(rng.integers(0, w - sw + 1)) if sw < w else 0
    ch, cw = min(h, sh), min(w, sw)
    out_c[oy : oy + ch, ox : ox + cw] = color[y : y + ch, x : x + cw]
    out_l[oy : oy + ch, ox : ox + cw] = label[y : y + ch, x : x + cw]
    return out_c, out_l


def photometric(color: np.ndarray, strength: float, rng: np.random.Generator) -> np.ndarray:
    """A camera's look, drawn at random (``strength`` 1 = the default ranges): exposure (a gain of
    ``exp(N(0, 0.3))``), white balance (warm or cool, and a small tint), saturation (0.5-1.2), a
    Gaussian blur (half the images, sigma 0.3-1.5 px), sensor noise (sigma up to 6 of 255) and a
    JPEG re-encode (half the images, quality 30-95)."""
    img = color.astype(np.float32) / 255.0
    gain = np.exp(rng.normal(0, 0.3 * strength))
    temperature = rng.normal(0, strength)
    white = np.exp(temperature * np.array([0.06, 0.0, -0.07]) + rng.normal(0, 0.02 * strength, 3))
    img = np.clip(img * (gain * white).astype(np.float32), 0, 1)
    saturation = rng.uniform(1 - 0.5 * min(strength, 1.5), 1 + 0.2 * strength)
    gray = img @ np.array([0.299, 0.587, 0.114], np.float32)
    img = gray[..., None] + (img - gray[..., None]) * saturation
    if rng.random() < 0.5 * min(strength, 2.0):
        img = cv2.GaussianBlur(img, (0, 0), float(rng.uniform(0.3, 1.5)))
    img = img + rng.normal(0, rng.uniform(0, 6 / 255 * strength), img.shape).astype(np.float32)
    out = np.clip(np.round(img * 255), 0, 255).astype(np.uint8)
    if rng.random() < 0.5 * min(strength, 2.0):
        quality = int(rng.integers(30, 96))
        ok, buf = cv2.imencode(".jpg", out[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, quality])
        out = cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1]
    return np.ascontiguousarray(out)


def _jitter(color: np.ndarray, amount: float, rng: np.random.Generator) -> np.ndarray:
    """Random brightness, contrast and saturation factors in ``1 ± amount``."""
    b, c, s = rng.uniform(1 - amount, 1 + amount, size=3)
    img = color.astype(np.float32) * b
    mean = img.mean()
    img = (img - mean) * c + mean
    gray = img.mean(axis=2, keepdims=True)
    img = (img - gray) * s + gray
    return np.clip(img, 0, 255).astype(np.uint8)
