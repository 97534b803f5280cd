"""`jpseg view` in a real browser: headless Chromium (software WebGL) opens the viewer on the
example room's prediction. The page shows the floor's and the wall's palette colours (lit as the
previews are: the colour times one shade per pixel) over a clear share of it; after switching to
the confidence layer through viser's API it shows the confidence colour map instead; unlit, the
floor is drawn in exactly its palette colour (viser's tone mapping undone)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from chromium import Browser, chromium

from jpseg import api
from jpseg.classes import PALETTE
from jpseg.view.layers import confidence_colors

pytestmark = pytest.mark.skipif(chromium() is None, reason="no chromium (.ci/run installs Debian's)")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scene1000_00"
WALL, FLOOR = PALETTE[1], PALETTE[2]


@pytest.fixture(scope="module")
def example_root(tmp_path_factory):
    """``jpseg predict examples/scene1000_00`` with the bundled weights, at a coarser stride and
    without the geometry blend: 25 s rather than 100 s on 2 cores, its floor and walls labelled
    as by the defaults (IoU 0.97 and 0.86 against 0.99 and 0.87)."""
    root = tmp_path_factory.mktemp("example") / "jpseg-out"
    api.predict(str(EXAMPLE), out=root, stride=0.9, geometry_share=0.0)
    return root


def share(image: np.ndarray, colours: np.ndarray, shaded: bool = True, step: int = 4) -> float:
    """The share of the page (every ``step``-th pixel each way) drawn in one of ``colours`` (K, 3),
    times a shade in [0.3, 1] where ``shaded`` (else exactly), to within 6 levels (2 unshaded)."""
    pixels = image[::step, ::step].reshape(-1, 3).astype(np.float64)
    c = np.asarray(colours, np.float64).reshape(-1, 3)
    scale = pixels @ c.T / (c * c).sum(axis=1) if shaded else np.ones((len(pixels), len(c)))
    off = np.abs(pixels[:, None, :] - scale[..., None] * c[None]).max(axis=-1)
    fits = (scale >= 0.3) & (scale <= 1.02) & (off <= (6 if shaded else 2))
    return float(fits.any(axis=1).mean())


def test_the_browser_shows_the_labels_then_the_confidence(example_root):
    viewer = api.view(str(example_root))
    try:
        with Browser(1280, 800) as browser:
            browser.open(viewer.url)
            labels = browser.settled()
            floor, wall = share(labels, FLOOR), share(labels, WALL)
            print(f"labels layer: floor {floor:.1%}, wall {wall:.1%} of the page")
            assert floor > 0.12 and wall > 0.04

            viewer.layer.value = "confidence"
            confidence = browser.settled(unlike=labels)
            viridis = confidence_colors(np.linspace(0, 1, 256))
            mapped = share(confidence, viridis, step=8)
            left = share(confidence, FLOOR), share(confidence, WALL)
            print(f"confidence layer: floor {left[0]:.2%}, wall {left[1]:.2%}, the colour map {mapped:.1%}")
            assert max(left) < 0.01 and mapped > 0.2
            assert share(labels, viridis, step=8) < 0.02

            viewer.layer.value, viewer.shading.value = "labels", False
            flat = browser.settled(unlike=confidence)
            assert share(flat, FLOOR, shaded=False) > 0.12  # exactly (152, 223, 138), as the legend
    finally:
        viewer.stop()
