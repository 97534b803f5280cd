"""examples/demo_report.py: the costliest confusion pairs and the learning curves it reports."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("demo_report", REPO / "examples" / "demo_report.py")
demo_report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(demo_report)


def test_costly_pairs_by_hand() -> None:
    confusion = np.zeros((41, 41), np.uint64)  # nyu40 ids [gt][pred]
    confusion[5, 5], confusion[5, 6], confusion[1, 2] = (
        30,
        10,
        5,
    )  # chair: 30 right, 10 as sofa; wall: 5 as floor
    confusion[1, 40] = 50  # predicted outside the classes: not a pair of two classes
    confusion[7, 7], confusion[7, 14] = 1, 3  # table: 3 as desk
    pairs = demo_report.costly_pairs(confusion, top=3)
    assert [(p["truth"], p["predicted"], p["vertices"]) for p in pairs] == [
        ("chair", "sofa", 10), ("wall", "floor", 5), ("table", "desk", 3)
    ]  # fmt: skip
    assert pairs[0]["share_of_truth"] == 10 / 40 and pairs[1]["share_of_truth"] == 5 / 55
    assert pairs[2]["share_of_truth"] == 3 / 4


def test_curve_reads_validations_only(tmp_path) -> None:
    (tmp_path / "log.csv").write_text(
        "step,loss,val_miou,elapsed_s\n10,1.0,,5.0\n20,0.9,0.25,12.5\n30,0.8,,20.0\n40,0.7,0.5,31.0\n"
    )
    assert demo_report.curve(tmp_path) == [(12.5, 0.25), (31.0, 0.5)]
