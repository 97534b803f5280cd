"""ScanNet-exact counting: hand-computed confusion matrices and the official report layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from jpseg.classes import CLASS_NAMES, VALID_CLASS_IDS
from jpseg.evaluate import (
    Evaluation,
    class_scores,
    confusion_matrix,
    confusion_pairs,
    mean_iou,
    official_report,
    summarize,
)


def scores_by_id(gt, pred):
    return {s.nyu40_id: s for s in class_scores(confusion_matrix(np.array(gt), np.array(pred)))}


def test_hand_computed_ious_with_invalid_and_ignored():
    # v0 wall->wall (tp); v1 wall->floor (fn wall, fp floor); v2 wall->0 (fn wall only);
    # v3,v4 floor->floor; v5 gt 0 and v6 gt 22 are ignored whatever is predicted; v7 cabinet->40.
    gt = [1, 1, 1, 2, 2, 0, 22, 3]
    pred = [1, 2, 0, 2, 2, 5, 1, 40]
    s = scores_by_id(gt, pred)
    assert (s[1].tp, s[1].fp, s[1].fn) == (1, 0, 2)
    assert (s[2].tp, s[2].fp, s[2].fn) == (2, 1, 0)
    assert (s[3].tp, s[3].fp, s[3].fn) == (0, 0, 1)
    assert s[1].iou == 1 / 3 and s[2].iou == 2 / 3 and s[3].iou == 0.0
    assert math.isnan(s[5].iou)  # chair only predicted on an ignored vertex: absent
    assert mean_iou(x.iou for x in s.values()) == pytest.approx((1 / 3 + 2 / 3 + 0.0) / 3, abs=0)


@pytest.mark.parametrize("bad", [0, 13, 40, -1, 1000, 41])
def test_out_of_range_predictions_are_false_negatives_only(bad):
    s = scores_by_id([4, 4, 6], [bad, 4, 6])
    assert (s[4].tp, s[4].fp, s[4].fn) == (1, 0, 1)
    assert s[6].iou == 1.0
    assert all(x.fp == 0 for x in s.values())


def test_class_predicted_but_absent_from_gt_scores_zero():
    s = scores_by_id([1, 1], [1, 7])
    assert s[7].iou == 0.0 and s[7].fp == 1
    assert s[1].iou == 0.5


def test_ground_truth_against_itself_is_one():
    rng = np.random.default_rng(0)
    gt = rng.choice(np.array([0, 22, 40, *VALID_CLASS_IDS]), size=5000)
    result = Evaluation(confusion_matrix(gt, gt), ["s"])
    assert all(x.iou == 1.0 for x in result.scores)
    assert result.miou == 1.0


@pytest.mark.parametrize(
    "low, high, dtype",
    [(-2, 45, np.int64), (0, 45, np.int64), (0, 45, np.uint8), (0, 100, np.uint8), (0, 130, np.int32)],
)  # ids below 100 take the pair-count path, others the lookup tables
def test_confusion_counts_match_per_class_masks(low, high, dtype):
    rng = np.random.default_rng(1)
    gt = rng.integers(low, high, 20000).astype(dtype)
    pred = rng.integers(low, high, 20000).astype(dtype)
    valid = np.isin(gt, VALID_CLASS_IDS)
    matrix = confusion_matrix(gt, pred)
    for c in VALID_CLASS_IDS:  # every cell of a valid row, by a mask
        for p in VALID_CLASS_IDS:
            assert matrix[c, p] == np.sum((gt == c) & (pred == p))
        assert matrix[c, 40] == np.sum((gt == c) & ~np.isin(pred, VALID_CLASS_IDS))
    assert matrix.sum() == valid.sum()
    for s in class_scores(confusion_matrix(gt, pred)):
        c = s.nyu40_id
        assert s.tp == np.sum(valid & (gt == c) & (pred == c))
        assert s.fn == np.sum(valid & (gt == c) & (pred != c))
        assert s.fp == np.sum(valid & (gt != c) & (pred == c))


def test_mean_is_sequential_sum_over_defined_classes():
    values = [0.1, 0.2, math.nan, 0.7]
    assert mean_iou(values) == (0.1 + 0.2 + 0.7) / 3


def test_official_report_layout():
    gt = np.repeat(np.array(VALID_CLASS_IDS), 3)
    pred = gt.copy()
    pred[0] = 2  # one wall vertex predicted as floor
    text = official_report(Evaluation(confusion_matrix(gt, pred), ["s"]))
    lines = text.split("\n")
    assert lines[0] == "iou scores"
    assert lines[1] == "wall          (1 ): 0.667"
    assert lines[2] == "floor         (2 ): 0.750"
    assert lines[16] == "shower curtain(28): 1.000"
    assert lines[21:23] == ["", "confusion matrix"]
    assert lines[23] == "\t\t\t" + "".join(f"{i:<8d}" for i in VALID_CLASS_IDS)
    assert lines[24] == "wall          (1 )\t2.000\t1.000" + "\t0.000" * 18
    assert lines[25].startswith("floor         (2 )\t0.000\t3.000\t0.000")
    assert len(lines) == 45 and lines[-1] == "" and text.endswith("0.000\t3.000\n")
    assert [ln[:14].rstrip() for ln in lines[1:21]] == list(CLASS_NAMES)


def test_summarize_by_hand():
    # wall: 2 of 3 right (one taken for floor); floor: 1 of 1; gt 0 is not counted (nor its pred 5)
    s = summarize(confusion_matrix(np.array([1, 1, 1, 2, 0]), np.array([1, 1, 2, 2, 5])))
    assert s["counted"] == 4 and s["accuracy"] == 3 / 4
    assert (s["class_iou"]["wall"], s["class_iou"]["floor"], s["class_iou"]["chair"]) == (2 / 3, 1 / 2, None)
    assert s["miou"] == (2 / 3 + 1 / 2) / 2
    assert s["class_accuracy"]["wall"] == 2 / 3 and s["mean_class_accuracy"] == (2 / 3 + 1.0) / 2
    assert math.isnan(summarize(confusion_matrix(np.array([0]), np.array([1])))["miou"])


def test_confusion_pairs_by_hand():
    confusion = np.zeros((41, 41), np.uint64)  # nyu40 ids [gt][pred]
    confusion[5, 5], confusion[5, 6] = 30, 10  # chair: 30 right, 10 as sofa
    confusion[1, 2] = 5  # wall: 5 as floor
    confusion[1, 40] = 50  # wall predicted outside the classes: not a pair, but in the wall's share
    confusion[7, 7], confusion[7, 14], confusion[7, 6] = 1, 3, 3  # table: 3 as desk, 3 as sofa (a tie)
    pairs = confusion_pairs(confusion, top=4)
    assert [(p["truth"], p["predicted"], p["vertices"]) for p in pairs] == [
        ("chair", "sofa", 10),
        ("wall", "floor", 5),
        ("table", "sofa", 3),
        ("table", "desk", 3),
    ]
    assert [p["share_of_truth"] for p in pairs] == [10 / 40, 5 / 55, 3 / 7, 3 / 7]
    assert len(confusion_pairs(confusion, top=10)) == 4  # no empty pairs
    by_share = confusion_pairs(confusion, top=4, by_share=True)  # table 3/7 each, chair 10/40, wall 5/55
    assert [(p["truth"], p["predicted"]) for p in by_share] == [
        ("table", "sofa"),
        ("table", "desk"),
        ("chair", "sofa"),
        ("wall", "floor"),
    ]


def test_auroc_is_the_share_of_positive_negative_pairs_ranked_right() -> None:
    from jpseg.evaluate import auroc

    rng = np.random.default_rng(3)
    scores = rng.integers(0, 6, 300).astype(float)  # many ties
    positive = rng.random(300) < scores / 8
    pos, neg = scores[positive], scores[~positive]
    brute = ((pos[:, None] > neg[None, :]) + 0.5 * (pos[:, None] == neg[None, :])).mean()
    assert abs(auroc(scores, positive) - brute) < 1e-12
    assert auroc([0.1, 0.2, 0.9], [False, False, True]) == 1.0
    assert auroc([0.9, 0.2], [False, True]) == 0.0
    assert auroc([1.0, 2.0], [True, True]) is None
