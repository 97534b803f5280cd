"""examples/demo_report.py: the learning curves it reports."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("demo_report", REPO / "examples" / "demo_report.py")
demo_report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(demo_report)


def test_curve_reads_validations_only(tmp_path) -> None:
    (tmp_path / "log.csv").write_text(
        "step,loss,val_miou,elapsed_s\n10,1.0,,5.0\n20,0.9,0.25,12.5\n30,0.8,,20.0\n40,0.7,0.5,31.0\n"
    )
    assert demo_report.curve(tmp_path) == [(12.5, 0.25), (31.0, 0.5)]


def test_choice_table_rows_by_share_and_the_chosen_pair() -> None:
    rows = [
        {"share": 0.5, "vote": "segments", "miou": 0.6, "accuracy": 0.9},
        {"share": 0.0, "vote": "vertex", "miou": 0.5, "accuracy": 0.85},
        {"share": 0.0, "vote": "segments", "miou": 0.55, "accuracy": 0.875},
    ]
    choice = {
        "rule": "highest",
        "val_scenes": ["a", "b"],
        "rows": rows,
        "chosen": {"share": 0.5, "vote": "segments"},
    }
    lines = demo_report.choice_table(choice)
    assert "2 val rooms" in lines[2] and "chosen: share 0.5, segments vote" in lines[2]
    assert lines[6:8] == ["| 0 | 50.0 / 85.0 | 55.0 / 87.5 |", "| 0.5 | – | 60.0 / 90.0 |"]


def test_the_joint_predictions_must_come_from_the_run_shipped(tmp_path) -> None:
    """The report ships ``--joint-run``'s network with the joint predictions' scores: every
    prediction's stamp must name that file's hash, else a one-line exit naming the prediction."""
    from jpseg.io.stamp import sha256

    run = tmp_path / "points" / "run-average"
    run.mkdir(parents=True)
    (run / "best.safetensors").write_bytes(b"the average")
    (tmp_path / "points" / "run-more-3").mkdir()
    (tmp_path / "points" / "run-more-3" / "best.safetensors").write_bytes(b"round 3")
    predictions = tmp_path / "points" / "out" / "predictions"
    predictions.mkdir(parents=True)
    stamp = {"weights": {"points": {"name": "best.safetensors", "sha256": sha256(run / "best.safetensors")}}}
    for scene in ("scene1007_00", "scene1010_00"):
        (predictions / f"{scene}.json").write_text(json.dumps({"stamp": stamp}))
    demo_report.check_joint(tmp_path, "points/run-average")
    with pytest.raises(
        SystemExit, match=r"scene1007_00.json: predicted with other joint weights .*run-more-3"
    ):
        demo_report.check_joint(tmp_path, "points/run-more-3")
