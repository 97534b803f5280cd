"""The photometric augmentation of the 2D network's training: seeded, off means off, and each
change moves the image the way a camera would."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.image.data import Augment, ImageSet, photometric, read_color
from jpseg.train.image import ImageTrainConfig


def _image() -> np.ndarray:
    rng = np.random.default_rng(0)
    base = cv2.resize(rng.uniform(40, 200, (6, 8, 3)).astype(np.float32), (64, 48))
    return base.astype(np.uint8)


def test_same_seed_same_image_and_other_seeds_differ() -> None:
    img = _image()
    a = photometric(img, 1.0, np.random.default_rng(7))
    b = photometric(img, 1.0, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert a.dtype == np.uint8 and a.shape == img.shape
    others = [photometric(img, 1.0, np.random.default_rng(s)) for s in range(8)]
    assert len({o.tobytes() for o in others}) == 8 and not any(np.array_equal(o, img) for o in others)


def test_off_leaves_the_image_unchanged() -> None:
    img = _image()
    labels = np.zeros(img.shape[:2], np.uint8)[None]
    images = ImageSet(img[None], labels)
    off = Augment(scale=(1.0, 1.0), flip=False, jitter=0.0, photometric=0.0)
    colors, _ = images.batch(np.array([0]), off, [np.random.default_rng(3)])
    np.testing.assert_array_equal(colors[0].permute(1, 2, 0).numpy(), img)
    assert ImageTrainConfig().augment.photometric == 1.0, "on by default"
    assert ImageTrainConfig(photometric=0.0).augment.photometric == 0.0


def test_exposure_moves_mean_brightness_its_way() -> None:
    """The gain is exp(N(0, 0.3)): the seeds whose first draw is positive brighten the image, the
    others darken it (the rest of the chain averages out: saturation and noise keep the mean)."""
    img = np.full((48, 64, 3), 110, np.uint8)
    for seed in range(12):
        gain = np.exp(np.random.default_rng(seed).normal(0, 0.3))
        out = photometric(img, 1.0, np.random.default_rng(seed)).astype(np.float64)
        if abs(np.log(gain)) > 0.15:
            assert np.sign(out.mean() - 110) == np.sign(gain - 1), (seed, gain, out.mean())


def test_train_image_documents_the_option() -> None:
    result = CliRunner().invoke(cli, ["train", "image", "--help"])
    assert result.exit_code == 0 and "--photometric" in result.output and "JPEG" in result.output
    bad = CliRunner().invoke(cli, ["train", "image", "--photometric", "-1"])
    assert bad.exit_code == 2 and "--photometric" in bad.output


def test_a_jpeg_cut_short_is_refused_before_libjpeg_prints_anything(tmp_path, capfd):
    rgb = np.random.default_rng(0).integers(0, 255, (24, 32, 3), dtype=np.uint8)
    _, data = cv2.imencode(".jpg", rgb[..., ::-1])
    whole, cut = tmp_path / "whole.jpg", tmp_path / "cut.jpg"
    whole.write_bytes(data.tobytes())
    cut.write_bytes(data.tobytes()[: len(data) // 2])
    np.testing.assert_array_equal(read_color(whole), cv2.cvtColor(cv2.imread(str(whole)), cv2.COLOR_BGR2RGB))
    with pytest.raises(InputError, match=f"^{cut}: truncated JPEG"):
        read_color(cut)
    assert capfd.readouterr().err == ""  # libjpeg's 'Premature end of JPEG file' never ran
