"""The 2D network: shapes, FLOP counting, weights round trip, and the data pipeline."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from jpseg.classes import IGNORE_INDEX
from jpseg.errors import InputError
from jpseg.image.data import Augment, ImageSet, _crop_or_pad
from jpseg.image.network import (
    FEATURE_CHANNELS,
    NetworkConfig,
    build_network,
    count_flops,
    network_from_weights,
)
from jpseg.weights import save_weights


@pytest.mark.parametrize("size", [(64, 48), (70, 50)])
def test_small_network_gives_256_channel_features_at_quarter_resolution(size: tuple[int, int]) -> None:
    w, h = size
    model = build_network().eval()
    with torch.inference_mode():
        feats, logits = model(torch.randint(0, 256, (2, 3, h, w), dtype=torch.uint8))
    assert feats.shape == (2, FEATURE_CHANNELS, -(-h // 4), -(-w // 4))
    assert logits.shape == (2, 20, -(-h // 4), -(-w // 4))
    assert (feats >= 0).all()  # the decoder ends in BN + ReLU, as DeepLab's decoder_conv1


def test_large_encoder_builds_and_runs() -> None:
    model = build_network(NetworkConfig.preset("large")).eval()
    with torch.inference_mode():
        feats, logits = model(torch.zeros(1, 3, 32, 32))
    assert feats.shape == (1, 256, 8, 8) and logits.shape == (1, 20, 8, 8)


def test_count_flops_counts_two_per_multiply_add() -> None:
    # conv 3→4, 3×3, stride 1, padding 1 on 10×12: 2·(4·10·12)·(3·9); depthwise 4, 3×3: 2·(4·10·12)·9
    model = nn.Sequential(nn.Conv2d(3, 4, 3, padding=1), nn.Conv2d(4, 4, 3, padding=1, groups=4))
    assert count_flops(model, 10, 12) == 2 * 480 * 27 + 2 * 480 * 9


def test_config_round_trip_and_unknown_keys() -> None:
    cfg = NetworkConfig.preset("large")
    assert NetworkConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(ValueError, match="unknown"):
        NetworkConfig.from_dict({"encoder": "small", "colour": 1})
    with pytest.raises(ValueError):
        NetworkConfig.preset("huge")


def test_weights_round_trip_and_mismatched_config(tmp_path) -> None:
    torch.manual_seed(0)
    model = build_network().eval()
    path = tmp_path / "w.safetensors"
    save_weights(
        path, model.state_dict(), "image", {"network": model.config.to_dict(), "image_size": [64, 48]}
    )
    loaded, meta = network_from_weights(path)
    assert meta["config"]["image_size"] == [64, 48]
    x = torch.randint(0, 256, (1, 3, 48, 64), dtype=torch.uint8)
    with torch.inference_mode():
        torch.testing.assert_close(loaded(x)[0], model(x)[0])
    wrong = tmp_path / "wrong.safetensors"
    save_weights(wrong, model.state_dict(), "image", {"network": NetworkConfig.preset("large").to_dict()})
    with pytest.raises(InputError, match="do not match"):
        network_from_weights(wrong)


def test_image_set_loads_resizes_and_maps_labels(tmp_path) -> None:
    import cv2

    color = np.zeros((24, 32, 3), np.uint8)
    color[:, 16:] = (255, 0, 0)  # right half red (RGB)
    label = np.zeros((24, 32), np.uint8)
    label[:, :16] = 1  # wall → index 0
    label[:, 16:] = 13  # pillow: not a benchmark class → ignored
    cv2.imwrite(str(tmp_path / "c.png"), cv2.cvtColor(color, cv2.COLOR_RGB2BGR))
    cv2.imwrite(str(tmp_path / "l.png"), label)
    images = ImageSet.load([(tmp_path / "c.png", tmp_path / "l.png")], (16, 12))
    assert images.colors.shape == (1, 12, 16, 3) and images.labels.shape == (1, 12, 16)
    assert (images.colors[0, :, 9:, 0] == 255).all() and (images.colors[0, :, :7] == 0).all()
    assert (images.labels[0, :, :8] == 0).all() and (images.labels[0, :, 8:] == IGNORE_INDEX).all()
    np.testing.assert_array_equal(images.class_counts()[:2], [96, 0])


def test_augmentation_is_reproducible_and_keeps_labels_aligned() -> None:
    rng = np.random.default_rng(0)
    labels = np.kron(rng.integers(0, 20, (3, 4)), np.ones((4, 4)))[None].astype(np.uint8)  # 4×4 blocks
    colors = np.repeat((labels * 10)[..., None], 3, axis=-1).astype(np.uint8)
    images = ImageSet(colors, labels)
    aug = Augment(scale=(0.5, 2.0), flip=True, jitter=0.0, photometric=0.0)
    a = images.batch(np.array([0, 0]), aug, [np.random.default_rng(5), np.random.default_rng(6)])
    b = images.batch(np.array([0, 0]), aug, [np.random.default_rng(5), np.random.default_rng(6)])
    torch.testing.assert_close(a[0], b[0])
    torch.testing.assert_close(a[1], b[1])
    assert a[0].shape == (2, 3, 12, 16) and a[1].shape == (2, 12, 16)
    # colours were made from labels: where a label survives its colour matches, except where the
    # bilinear colour resize blends two blocks along their border
    col, lab = a[0][:, 0].numpy(), a[1].numpy()
    keep = lab != IGNORE_INDEX
    assert np.mean(col[keep] == lab[keep] * 10) > 0.6  # misaligned blocks would match ~5 %
    flipped = images.batch(
        np.array([0]),
        Augment(scale=(1.0, 1.0), flip=True, jitter=0.0, photometric=0.0),
        [np.random.default_rng(2)],
    )  # this seed flips
    assert (flipped[1][0].numpy() == labels[0, :, ::-1]).all()
    np.testing.assert_array_equal(flipped[0][0, 0].numpy(), labels[0, :, ::-1] * 10)
    plain = images.batch(np.array([0]), Augment.none())
    np.testing.assert_array_equal(plain[1][0].numpy(), labels[0])


def test_crop_or_pad_pads_with_ignore() -> None:
    color = np.full((4, 6, 3), 7, np.uint8)
    label = np.full((4, 6), 3, np.uint8)
    c, lab = _crop_or_pad(color, label, 8, 5, np.random.default_rng(0))
    assert c.shape == (5, 8, 3) and lab.shape == (5, 8)
    assert (lab == 3).sum() == 24 and (lab == IGNORE_INDEX).sum() == 16
    assert (c[lab == 3] == 7).all() and (c[lab == IGNORE_INDEX] == 0).all()
