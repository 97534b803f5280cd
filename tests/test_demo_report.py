"""examples/demo_report.py: the learning curves it reports."""

from __future__ import annotations

import importlib.util
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("demo_report", REPO / "examples" / "demo_report.py")
demo_report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(demo_report)


def test_curve_reads_validations_only(tmp_path) -> None:
    (tmp_path / "log.csv").write_text(
        "step,loss,val_miou,elapsed_s\n10,1.0,,5.0\n20,0.9,0.25,12.5\n30,0.8,,20.0\n40,0.7,0.5,31.0\n"
    )
    assert demo_report.curve(tmp_path) == [(12.5, 0.25), (31.0, 0.5)]
