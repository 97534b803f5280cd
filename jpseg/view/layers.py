"""A scene's layers as per-vertex colours, its legend, and the classes hidden or highlighted.

Labels are drawn in ScanNet's palette; the confidence in viridis (0 dark purple, 1 yellow); the
errors as ``jpseg eval`` counts them: a vertex whose ground truth is one of the 20 benchmark
classes is right or wrong, any other is unannotated (eval leaves it out).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jpseg.classes import CLASS_NAMES, NYU40_NAMES, is_valid_id, palette_colors
from jpseg.evaluate import confusion_matrix, summarize
from jpseg.view.scenes import ViewScene

SCAN, LABELS, CONFIDENCE, LABELS_2D, GROUND_TRUTH, ERRORS = (
    "scan colours",
    "labels",
    "confidence",
    "2D-only labels",
    "ground truth",
    "errors",
)
ERROR_KINDS = ("right", "wrong", "unannotated")
ERROR_COLORS = np.array([(44, 160, 44), (214, 39, 40), (190, 190, 190)], np.uint8)
ERROR_COLORS.setflags(write=False)
FADED = 0.8  # share of white mixed into the colours of the classes that are not highlighted


def available(scene: ViewScene) -> list[str]:
    """The layers a scene has, in the panel's order."""
    has = {
        SCAN: scene.mesh.colors is not None,
        LABELS: True,
        CONFIDENCE: scene.mesh.confidence is not None,
        LABELS_2D: scene.labels_2d is not None,
        GROUND_TRUTH: scene.ground_truth is not None,
        ERRORS: scene.ground_truth is not None,
    }
    return [layer for layer, present in has.items() if present]


def layer_colors(scene: ViewScene, layer: str) -> np.ndarray:
    """RGB (N, 3) uint8 of every vertex in ``layer``."""
    if layer == SCAN:
        return scene.mesh.colors
    if layer == CONFIDENCE:
        return confidence_colors(scene.mesh.confidence)
    if layer == ERRORS:
        return ERROR_COLORS[error_kinds(scene.mesh.labels, scene.ground_truth)]
    return palette_colors(layer_labels(scene, layer))


def layer_labels(scene: ViewScene, layer: str) -> np.ndarray:
    """The labels that the legend's hiding and highlighting act on in ``layer``: those it shows (the
    ground truth, the 2D-only labels), else the prediction's."""
    if layer == GROUND_TRUTH:
        return scene.ground_truth
    if layer == LABELS_2D:
        return scene.labels_2d
    return scene.mesh.labels


def confidence_colors(confidence: np.ndarray) -> np.ndarray:
    """RGB (N, 3) uint8 of confidences in [0, 1] in OpenCV's viridis (256 steps)."""
    import cv2

    steps = np.round(np.clip(np.asarray(confidence, np.float64), 0.0, 1.0) * 255).astype(np.uint8)
    return cv2.applyColorMap(steps.reshape(-1, 1), cv2.COLORMAP_VIRIDIS).reshape(-1, 3)[:, ::-1].copy()


def error_kinds(prediction: np.ndarray, ground_truth: np.ndarray) -> np.ndarray:
    """Per vertex 0 right, 1 wrong, 2 unannotated (ground truth outside the 20 classes), as uint8."""
    counted = is_valid_id(ground_truth)
    return np.where(counted, (prediction != ground_truth).astype(np.uint8), 2).astype(np.uint8)


@dataclass(frozen=True)
class LegendRow:
    """One class of the legend: its id, name and colour; its share of the predicted vertices and
    of the ground truth's; the prediction's IoU (None where there is no ground truth, the class is
    none of the 20 or its IoU is undefined)."""

    nyu40_id: int
    name: str
    rgb: tuple[int, int, int]
    share: float
    truth_share: float | None
    iou: float | None


def legend(scene: ViewScene) -> list[LegendRow]:
    """The classes present in the prediction, the 2D-only labels or the ground truth, in id order."""
    labelings = [x for x in (scene.mesh.labels, scene.labels_2d, scene.ground_truth) if x is not None]
    ids = np.unique(np.concatenate(labelings))
    ious = {}
    if scene.ground_truth is not None:
        ious = summarize(confusion_matrix(scene.ground_truth, scene.mesh.labels))["class_iou"]
    rows = []
    for nyu, rgb in zip(ids.tolist(), palette_colors(ids).tolist(), strict=True):
        name = NYU40_NAMES[nyu]
        truth = scene.ground_truth
        rows.append(
            LegendRow(
                nyu,
                name,
                tuple(rgb),
                float(np.mean(scene.mesh.labels == nyu)),
                None if truth is None else float(np.mean(truth == nyu)),
                ious.get(name) if name in CLASS_NAMES else None,
            )
        )
    return rows


def scores(scene: ViewScene) -> dict[str, float] | None:
    """The prediction's mIoU and vertex accuracy as ``jpseg eval`` counts them, and the shares of
    its vertices that are right, wrong and unannotated; None without ground truth."""
    if scene.ground_truth is None:
        return None
    summary = summarize(confusion_matrix(scene.ground_truth, scene.mesh.labels))
    kinds = (
        np.bincount(error_kinds(scene.mesh.labels, scene.ground_truth), minlength=3) / scene.mesh.num_vertices
    )
    out = {"miou": summary["miou"], "accuracy": summary["accuracy"]}
    out.update({kind: float(share) for kind, share in zip(ERROR_KINDS, kinds, strict=True)})
    return {k: v for k, v in out.items() if not (isinstance(v, float) and math.isnan(v))}


def shown_classes(
    colors: np.ndarray, labels: np.ndarray, hidden: set[int], highlighted: int | None
) -> tuple[np.ndarray, np.ndarray]:
    """``colors`` with every class but ``highlighted`` (when given) faded towards white, and the mask
    of the vertices shown (those whose label is not ``hidden``)."""
    shown = ~np.isin(labels, list(hidden))
    if highlighted is None:
        return colors, shown
    faded = np.where((labels == highlighted)[:, None], colors, colors * (1 - FADED) + 255 * FADED)
    return np.round(faded).astype(np.uint8), shown


def vertex_facts(scene: ViewScene, vertex: int) -> list[str]:
    """What the panel says of a picked vertex: its predicted class and confidence, its 2D-only
    label, its ground truth and whether the prediction is right there (markdown lines)."""
    predicted = int(scene.mesh.labels[vertex])
    lines = [f"**vertex {vertex:,}**", f"predicted: **{NYU40_NAMES[predicted]}**"]
    if scene.mesh.confidence is not None:
        lines[-1] += f", confidence {float(scene.mesh.confidence[vertex]):.2f}"
    if scene.labels_2d is not None:
        lines.append(f"2D-only: {NYU40_NAMES[int(scene.labels_2d[vertex])]}")
    if scene.ground_truth is not None:
        truth = int(scene.ground_truth[vertex])
        kind = ERROR_KINDS[int(error_kinds(scene.mesh.labels[vertex : vertex + 1], np.array([truth]))[0])]
        lines.append(f"ground truth: **{NYU40_NAMES[truth]}** ({kind})")
    return lines
