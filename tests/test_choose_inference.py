"""examples/choose_inference.py: its blend of saved probabilities is predict's blend."""

from __future__ import annotations

import importlib.util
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
