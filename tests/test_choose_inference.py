"""examples/choose_inference.py: its blend of saved probabilities is predict's blend."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from jpseg.points.window import WindowScores

REPO = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("choose_inference", REPO / "examples" / "choose_inference.py")
choose_inference = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(choose_inference)


@pytest.mark.parametrize("share", [0.0, 0.25, 0.5, 1.0])
def test_blend_of_saved_probabilities_is_predicts(share: float) -> None:
    rng = np.random.default_rng(3)
    n = 50
    votes_a, votes_b = rng.integers(0, 4, n), rng.integers(0, 3, n)  # zeros: vertices a network missed
    sums_a = rng.random((n, 20)).astype(np.float32) * votes_a[:, None]
    sums_b = rng.random((n, 20)).astype(np.float32) * votes_b[:, None]
    a, b = WindowScores(sums_a.copy(), votes_a, {}), WindowScores(sums_b.copy(), votes_b, {})
    saved_a, saved_b = a.probabilities(), b.probabilities()  # what --save-scores writes
    expected = a.blend_in(b, share).probabilities()
    np.testing.assert_allclose(
        choose_inference.blend(saved_a, saved_b, share), expected, rtol=1e-6, atol=1e-7
    )
    # a vertex only one network covered keeps that network's probabilities, whatever the share
    only_b = (votes_a == 0) & (votes_b > 0)
    assert only_b.any()
    np.testing.assert_allclose(expected[only_b], saved_b[only_b], rtol=1e-6)


def _choice(work: Path, share: float, vote: str) -> None:
    rows = [{"share": share, "vote": vote, "miou": 0.5, "accuracy": 0.9}]
    (work / "choice.json").write_text(json.dumps({"rows": rows, "chosen": {"share": share, "vote": vote}}))


@pytest.mark.parametrize(
    ("share", "vote", "words"), [(0.25, "segments", "0.25 segments"), (0.0, "vertex", "0 vertex")]
)
def test_recipe_reads_the_chosen_share_and_vote(tmp_path: Path, share: float, vote: str, words: str) -> None:
    """The recipe's own line (examples/train_demo.sh) reads what choice.json chose."""
    line = next(
        ln
        for ln in (REPO / "examples" / "train_demo.sh").read_text().splitlines()
        if ln.startswith("read -r SHARE VOTE")
    )
    _choice(tmp_path, share, vote)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    script = f'set -euo pipefail\nHERE={REPO / "examples"}\nWORK={tmp_path}\n{line}\necho "$SHARE $VOTE"\n'
    done = subprocess.run(["bash", "-c", script], env=env, capture_output=True, text=True, check=True)
    assert done.stdout.strip() == words


def test_chosen_without_a_choice_is_one_line(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="choice.json: no choice made yet"):
        choose_inference.main([str(tmp_path), "--chosen"])
