"""Confusion matrices and IoU, counted exactly as ScanNet's ``evaluate_semantic_label.py``.

Rules (see ``scannet_formats.md`` section 5): only vertices whose ground truth is one of the 20
benchmark ids count; a prediction outside the 20 goes to the "unknown" column 40 (a false negative
for the ground-truth class, a false positive for nobody); fp of class c comes from the other 19
valid ground-truth rows; IoU = tp / (tp + fp + fn) as one float64 division.

jpseg's two additions, where the official script gives no answer: a class with neither ground
truth nor predictions has IoU NaN (the official script crashes there) and is left out of the mean;
mIoU is the left-to-right float64 sum of the defined IoUs in benchmark order divided by their count
(= the sum over 20 divided by 20 whenever every class is present).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from jpseg.classes import CLASS_NAMES, UNKNOWN_ID, VALID_CLASS_IDS, is_valid_id, not_nyu40
from jpseg.errors import InputError
from jpseg.io.benchmark import read_labels
from jpseg.io.mesh import read_mesh
from jpseg.progress import NULL, Reporter

SIZE = UNKNOWN_ID + 1  # the official 41 x 41 matrix, indexed [gt][pred]
_IDS_OR_EDGES = np.arange(-1, SIZE + 1)  # the ids -1..SIZE that confusion_matrix clips to
_GT_ROW = (np.where(is_valid_id(_IDS_OR_EDGES), _IDS_OR_EDGES, SIZE) * SIZE).astype(np.intp)  # row offsets
_PRED_COLUMN = np.where(is_valid_id(_IDS_OR_EDGES), _IDS_OR_EDGES, UNKNOWN_ID).astype(np.intp)
RESULT_FILE = "semantic_label_evaluation.txt"
_IDS = np.array(VALID_CLASS_IDS)
_PAIR = 100  # ids below this are counted as (gt, pred) pairs directly


def confusion_matrix(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """The 41 x 41 uint64 confusion matrix [gt][pred] of one scene."""
    gt, pred = np.asarray(gt), np.asarray(pred)
    if gt.shape != pred.shape:
        raise ValueError(f"{pred.size} predictions for {gt.size} vertices")
    if gt.size and min(gt.min(), pred.min()) >= 0 and max(gt.max(), pred.max()) < _PAIR:
        # ids below 100 (every label file's): count the (gt, pred) pairs, then keep the valid
        # ground-truth rows and fold the columns outside the classes into UNKNOWN_ID
        pairs = np.bincount((gt.astype(np.intp) * _PAIR + pred).ravel(), minlength=_PAIR * _PAIR)
        pairs = pairs.reshape(_PAIR, _PAIR)
        out = np.zeros((SIZE, SIZE), np.uint64)
        rows = pairs[_IDS]
        out[_IDS[:, None], _IDS] = rows[:, _IDS]
        out[_IDS, UNKNOWN_ID] = rows.sum(1) - rows[:, _IDS].sum(1)
        return out
    # otherwise lookup tables over ids clipped to -1..SIZE: ground truth outside the classes goes
    # to an extra row SIZE that is dropped, a prediction outside them counts as UNKNOWN_ID
    index = _GT_ROW[np.clip(gt, -1, SIZE) + 1] + _PRED_COLUMN[np.clip(pred, -1, SIZE) + 1]
    counts = np.bincount(index.ravel(), minlength=(SIZE + 1) * SIZE)
    return counts[: SIZE * SIZE].astype(np.uint64).reshape(SIZE, SIZE)


@dataclass
class ClassScore:
    nyu40_id: int
    name: str
    tp: int
    fp: int
    fn: int

    @property
    def iou(self) -> float:
        denom = self.tp + self.fp + self.fn
        return float(self.tp) / float(denom) if denom else math.nan


def class_scores(confusion: np.ndarray) -> list[ClassScore]:
    """Per-class tp / fp / fn in benchmark order."""
    c = confusion.astype(np.int64)
    out = []
    for cid, name in zip(VALID_CLASS_IDS, CLASS_NAMES, strict=True):
        tp = int(c[cid, cid])
        fn = int(c[cid, :].sum()) - tp
        fp = int(c[_IDS[_IDS != cid], cid].sum())
        out.append(ClassScore(cid, name, tp, fp, fn))
    return out


def confusion_pairs(confusion: np.ndarray, top: int = 8, by_share: bool = False) -> list[dict[str, Any]]:
    """The ``top`` off-diagonal (ground truth, predicted) pairs of benchmark classes with the most
    vertices, or with ``by_share`` the largest shares of their ground-truth class's vertices (those
    predicted outside the classes included; what costs a class's IoU most). Ties in benchmark order,
    empty pairs left out."""
    sub = confusion[np.ix_(_IDS, _IDS)].astype(np.int64)
    np.fill_diagonal(sub, 0)
    truth = confusion[_IDS].astype(np.int64).sum(axis=1)
    key = sub / np.maximum(truth, 1)[:, None] if by_share else sub
    pairs = []
    for flat in np.argsort(-key, axis=None, kind="stable")[:top]:
        i, j = np.unravel_index(flat, sub.shape)
        if sub[i, j] == 0:
            break
        pairs.append(
            {
                "truth": CLASS_NAMES[i],
                "predicted": CLASS_NAMES[j],
                "vertices": int(sub[i, j]),
                "share_of_truth": float(sub[i, j] / truth[i]),
            }
        )
    return pairs


def auroc(scores: np.ndarray, positive: np.ndarray) -> float | None:
    """The area under the ROC curve of ``scores`` separating ``positive`` from the rest: the chance
    that a random positive scores above a random negative, ties counting half (Mann-Whitney U
    from the ranks); None when either side is empty."""
    scores = np.asarray(scores, np.float64).ravel()
    positive = np.asarray(positive, bool).ravel()
    n_pos, n_neg = int(positive.sum()), int((~positive).sum())
    if not n_pos or not n_neg:
        return None
    order = np.argsort(scores, kind="mergesort")
    ranks = np.empty(len(scores))
    sorted_scores = scores[order]
    first = np.concatenate([[True], sorted_scores[1:] != sorted_scores[:-1]])
    starts = np.flatnonzero(first)
    ends = np.append(starts[1:], len(scores))
    group = np.cumsum(first) - 1
    ranks[order] = ((starts + ends + 1) / 2.0)[group]  # the mean 1-based rank of each tie group
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def mean_iou(ious: Iterable[float]) -> float:
    """Left-to-right sum of the defined (non-NaN) IoUs divided by their count."""
    total, count = 0.0, 0
    for v in ious:
        if not math.isnan(v):
            total += v
            count += 1
    return total / count if count else math.nan


def summarize(confusion: np.ndarray) -> dict[str, Any]:
    """The scores of a 41 x 41 confusion matrix, as ``jpseg eval`` and the training logs report them:
    ``miou``, ``accuracy`` (over the counted vertices or pixels), ``mean_class_accuracy``, ``counted``
    (how many had a benchmark ground-truth class), and per class name ``class_iou`` and
    ``class_accuracy`` (None where undefined; the three means are NaN then)."""
    scores = class_scores(confusion)
    seen = confusion.astype(np.int64)[_IDS].sum(axis=1)  # ground truth of each class: tp + fn
    acc = [s.tp / float(n) if n else math.nan for s, n in zip(scores, seen, strict=True)]
    counted = int(seen.sum())
    return {
        "miou": mean_iou(s.iou for s in scores),
        "accuracy": sum(s.tp for s in scores) / float(counted) if counted else math.nan,
        "mean_class_accuracy": mean_iou(acc),
        "counted": counted,
        "class_iou": {s.name: _nan_to_none(s.iou) for s in scores},
        "class_accuracy": {s.name: _nan_to_none(a) for s, a in zip(scores, acc, strict=True)},
    }


@dataclass
class Evaluation:
    """The result of scoring a set of scenes."""

    confusion: np.ndarray
    scenes: list[str] = field(default_factory=list)
    #: prediction files holding ids outside nyu40's 0..40: (file, how many, of how many, one of them)
    foreign_ids: list[tuple[Path, int, int, int]] = field(default_factory=list)
    #: the same for ground truth (its vertices are not counted, as any outside the 20 classes)
    foreign_gt_ids: list[tuple[Path, int, int, int]] = field(default_factory=list)

    @property
    def scores(self) -> list[ClassScore]:
        return class_scores(self.confusion)

    @property
    def miou(self) -> float:
        return mean_iou(s.iou for s in self.scores)

    @property
    def absent_classes(self) -> list[str]:
        return [s.name for s in self.scores if math.isnan(s.iou)]

    def to_json(self) -> dict:
        summary = summarize(self.confusion)
        return {
            "scenes": len(self.scenes),
            "mean_iou": _nan_to_none(summary["miou"]),
            "accuracy": _nan_to_none(summary["accuracy"]),
            "mean_class_accuracy": _nan_to_none(summary["mean_class_accuracy"]),
            "classes": [
                {
                    "nyu40_id": s.nyu40_id,
                    "name": s.name,
                    "iou": _nan_to_none(s.iou),
                    "tp": s.tp,
                    "fp": s.fp,
                    "fn": s.fn,
                    "accuracy": summary["class_accuracy"][s.name],
                }
                for s in self.scores
            ],
            "absent_classes": self.absent_classes,
            "foreign_ids": _foreign_json(self.foreign_ids),
            "foreign_gt_ids": _foreign_json(self.foreign_gt_ids),
            "confusion_matrix": {
                "ids": list(range(SIZE)),
                "rows_gt_cols_pred": self.confusion.astype(np.int64).tolist(),
            },
            "scene_ids": self.scenes,
        }


def _nan_to_none(v: float) -> float | None:
    return None if math.isnan(v) else v


def _foreign_json(found: list[tuple[Path, int, int, int]]) -> list[dict[str, Any]]:
    return [
        {"file": str(path), "count": count, "of": total, "example": example}
        for path, count, total, example in found
    ]


def official_report(evaluation: Evaluation) -> str:
    """``semantic_label_evaluation.txt`` in the official script's exact layout."""
    lines = ["iou scores\n"]
    for s in evaluation.scores:
        lines.append(f"{s.name:<14s}({s.nyu40_id:<2d}): {s.iou:>5.3f}\n")
    lines.append("\nconfusion matrix\n")
    lines.append("\t\t\t" + "".join(f"{cid:<8d}" for cid in VALID_CLASS_IDS) + "\n")
    c = evaluation.confusion
    for cid, name in zip(VALID_CLASS_IDS, CLASS_NAMES, strict=True):
        lines.append(
            f"{name:<14s}({cid:<2d})" + "".join(f"\t{float(c[cid, k]):>5.3f}" for k in VALID_CLASS_IDS) + "\n"
        )
    return "".join(lines)


# ------------------------------------------------------------------------------ files and folders


def read_prediction(
    path: Path, num_vertices: int | None = None, truth: str = "the ground truth"
) -> np.ndarray:
    """Predicted nyu40 ids from a benchmark ``.txt`` or a labelled PLY; with ``num_vertices``, their
    count must match it (``truth`` names what holds that many, for the error)."""
    if path.suffix == ".txt":
        labels, what = read_labels(path), "labels"
    else:
        mesh = read_mesh(path)
        if mesh.labels is None:
            raise InputError("PLY has no 'label' vertex property", path)
        labels, what = mesh.labels.astype(np.int64), "labelled vertices"
    if num_vertices is not None and labels.size != num_vertices:
        raise InputError(f"{labels.size} {what} but {truth} has {num_vertices}", path)
    return labels


@dataclass(frozen=True)
class GroundTruth:
    """A scene's ground-truth loader that knows its file (named in errors and warnings): by default
    a benchmark ``.txt``; ``load`` reads it otherwise (a scene folder's segs + aggregation)."""

    path: Path
    load: Callable[[], np.ndarray] | None = None

    def __call__(self) -> np.ndarray:
        return read_labels(self.path) if self.load is None else self.load()


def _foreign(path: Path | str, ids: np.ndarray) -> tuple[Path | str, int, int, int] | None:
    """(file, how many, of how many, the first) of the ids outside nyu40's 0..40, None if none."""
    outside = not_nyu40(ids)
    if not outside.any():
        return None
    return path, int(np.count_nonzero(outside)), int(ids.size), int(ids[outside.argmax()])


def prediction_files(pred_dir: Path) -> dict[str, Path]:
    """scene id -> prediction file in a folder: ``<id>.txt`` (preferred), else ``<id>_labels.ply``."""
    if not pred_dir.is_dir():
        if pred_dir.exists():
            raise InputError(
                "is a file, not a folder (PRED is a folder of <scene>.txt or <scene>_labels.ply)", pred_dir
            )
        raise InputError("prediction folder does not exist", pred_dir)
    found: dict[str, Path] = {}
    for p in sorted(pred_dir.glob("*_labels.ply")):
        found[p.name[: -len("_labels.ply")]] = p
    for p in sorted(pred_dir.glob("*.txt")):
        if p.name != RESULT_FILE:
            found[p.stem] = p
    return found


def evaluate(
    pairs: Iterable[tuple[str, Path, Callable[[], np.ndarray]]],
    reporter: Reporter = NULL,
    total: int | None = None,
) -> Evaluation:
    """Score (scene id, prediction file, ground-truth loader) triples; the counts are exact integers.
    A loader with a ``path`` (:class:`GroundTruth`) has it named in errors and warnings."""
    confusion = np.zeros((SIZE, SIZE), np.uint64)
    pairs = list(pairs)
    scenes = [scene_id for scene_id, _, _ in pairs]

    foreign: list[tuple[Path, int, int, int]] = []
    foreign_gt: list[tuple[Path, int, int, int]] = []

    def count(
        pair: tuple[str, Path, Callable[[], np.ndarray]],
    ) -> tuple[np.ndarray, tuple | None, tuple | None]:
        scene_id, pred_path, load_gt = pair
        gt_path = getattr(load_gt, "path", None)
        gt = load_gt()
        truth = f"the ground truth {gt_path}" if gt_path is not None else f"the ground truth of {scene_id}"
        pred = read_prediction(pred_path, gt.size, truth)
        return confusion_matrix(gt, pred), _foreign(pred_path, pred), _foreign(gt_path or scene_id, gt)

    # scenes in parallel (reading, parsing and counting release the GIL), summed in order; the
    # first bad file in order raises, and the scenes not yet started are dropped
    pool = ThreadPoolExecutor(min(4, os.cpu_count() or 1))
    try:
        with reporter.task("evaluating", total) as advance:
            for matrix, odd, odd_gt in pool.map(count, pairs):
                confusion += matrix
                if odd is not None:
                    foreign.append(odd)
                if odd_gt is not None:
                    foreign_gt.append(odd_gt)
                advance()
    finally:
        pool.shutdown(cancel_futures=True)
    if not scenes:
        raise InputError("no scenes to evaluate")
    return Evaluation(confusion, scenes, foreign, foreign_gt)
