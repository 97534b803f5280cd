"""``train image``: a tiny run on hand-written view sets; exact resume; baselines; errors."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from click.testing import CliRunner
from safetensors.torch import load_file

from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.image.data import ImageSet
from jpseg.image.network import NetworkConfig, network_from_weights
from jpseg.io.layout import views_dir
from jpseg.io.scannet import SceneRef
from jpseg.progress import NullReporter
from jpseg.train.image import ImageTrainConfig, majority_baseline, train_image

W, H = 32, 24


def write_views(root: Path, scene_id: str, seed: int, count: int = 4) -> SceneRef:
    """A labelled view set whose colours follow the labels (wall left, floor right, a chair box)."""
    from jpseg.render.images import ViewImages
    from jpseg.render.views import FORMAT_VERSION, VIEWS_JSON, write_view

    rng = np.random.default_rng(seed)
    out = views_dir(root, scene_id, "synthetic")
    names = [f"{i:06d}" for i in range(count)]
    for n in names:
        label = np.ones((H, W), np.uint8)  # wall
        split = int(rng.integers(20, 27))
        label[:, split:] = 2  # floor
        y, x = rng.integers(0, H - 8), rng.integers(0, W - 8)
        label[y : y + 8, x : x + 8] = 5  # chair
        color = np.zeros((H, W, 3), np.uint8)
        color[label == 1] = (200, 200, 190)
        color[label == 2] = (90, 60, 30)
        color[label == 5] = (30, 90, 200)
        write_view(out, n, np.eye(4), ViewImages(color, np.zeros((H, W), np.uint16), label))
    meta = {
        "format": FORMAT_VERSION,
        "scene_id": scene_id,
        "source": "synthetic",
        "width": W,
        "height": H,
        "intrinsic": np.eye(3).tolist(),
        "label_images": True,
        "views": [{"name": n} for n in names],
    }
    (out / VIEWS_JSON).write_text(json.dumps(meta))
    return SceneRef(scene_id, root / scene_id / "mesh.ply", None)


def tiny_config(**changes) -> ImageTrainConfig:
    net = NetworkConfig(aspp_channels=16, decoder_channels=16, low_level_channels=8, dropout=0.1)
    base = dict(
        network=net.to_dict(),
        image_size=[W, H],
        batch_size=2,
        epochs=2,
        lr=1e-2,
        checkpoint_every=1,
        log_every=1,
    )
    base.update(changes)
    return ImageTrainConfig(**base)


@pytest.fixture()
def views(tmp_path):
    root = tmp_path / "out"
    train = [write_views(root, "scene1000_00", 0), write_views(root, "scene1001_00", 1)]
    val = [write_views(root, "scene1002_00", 2)]
    return root, train, val


def test_tiny_run_writes_log_weights_and_summary(tmp_path, views) -> None:
    root, train, val = views
    torch.set_num_threads(1)
    summary = train_image(tiny_config(), train, val, tmp_path / "run", root)
    assert summary["steps"] == 8 and summary["train_views"] == 8 and summary["val_views"] == 4
    assert len(summary["history"]) == 2 and summary["best_val_miou"] is not None
    base = summary["majority_baseline"]
    assert base["class"] == 1  # wall is the most frequent training class
    rows = (tmp_path / "run" / "log.csv").read_text().splitlines()
    assert rows[0].startswith("step,epoch,lr,loss") and len(rows) == 9
    model, meta = network_from_weights(tmp_path / "run" / "best.safetensors")
    assert meta["kind"] == "image" and meta["config"]["image_size"] == [W, H]
    assert meta["training"]["val"]["miou"] == summary["best_val_miou"]
    last = network_from_weights(tmp_path / "run" / "last.safetensors")[1]
    assert last["training"]["steps"] == 8
    with pytest.raises(InputError, match="--resume"):
        train_image(tiny_config(), train, val, tmp_path / "run", root)


class StopAfter(NullReporter):
    """A reporter whose progress callback interrupts the run after ``n`` steps."""

    def __init__(self, n: int):
        self.n = n

    def task(self, description, total=None):
        import contextlib

        @contextlib.contextmanager
        def manager():
            done = [0]

            def advance(k: int = 1, **fields) -> None:
                done[0] += k
                if description == "training" and done[0] > self.n:
                    raise KeyboardInterrupt

            yield advance

        return manager()


def test_interrupted_run_resumes_to_the_same_weights(tmp_path, views) -> None:
    root, train, val = views
    torch.set_num_threads(1)
    train_image(tiny_config(), train, val, tmp_path / "a", root)
    with pytest.raises(KeyboardInterrupt):
        train_image(tiny_config(), train, val, tmp_path / "b", root, reporter=StopAfter(5))
    resumed = train_image(tiny_config(), train, val, tmp_path / "b", root, resume=True)
    assert resumed["steps"] == 8
    a = load_file(str(tmp_path / "a" / "last.safetensors"))
    b = load_file(str(tmp_path / "b" / "last.safetensors"))
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    log_a = (tmp_path / "a" / "log.csv").read_text().splitlines()
    log_b = (tmp_path / "b" / "log.csv").read_text().splitlines()
    assert [r.split(",")[:4] for r in log_a] == [r.split(",")[:4] for r in log_b]


def test_majority_baseline_by_hand() -> None:
    train = ImageSet(np.zeros((1, 2, 2, 3), np.uint8), np.array([[[0, 0], [0, 1]]], np.uint8))
    val = ImageSet(np.zeros((1, 2, 2, 3), np.uint8), np.array([[[0, 0], [0, 1]]], np.uint8))
    base = majority_baseline(train, val)
    # wall predicted everywhere: wall IoU 3/4, floor IoU 0 → mIoU 0.375; accuracy 3/4
    assert base["class"] == 1 and base["miou"] == pytest.approx(0.375) and base["accuracy"] == 0.75


def test_no_view_sets_says_render_first(tmp_path) -> None:
    refs = [SceneRef("scene1000_00", tmp_path / "m.ply", None)]
    with pytest.raises(InputError, match="jpseg render"):
        train_image(tiny_config(), refs, [], tmp_path / "run", tmp_path / "out")


def test_cli_rejects_a_bad_image_size(tmp_path) -> None:
    result = CliRunner().invoke(cli, ["train", "image", "x", "--image-size", "big"])
    assert result.exit_code == 2 and "WIDTHxHEIGHT" in result.output


@pytest.mark.parametrize(
    "shape, size", [((2, 5, 6, 8), (24, 32)), ((1, 3, 7, 5), (30, 19)), ((1, 2, 4, 4), (4, 4))]
)
def test_upsample_equals_bilinear_interpolation(shape, size):
    from jpseg.train.image import upsample

    x = torch.randn(*shape, dtype=torch.float64).float().requires_grad_()
    ref = torch.nn.functional.interpolate(x, size=size, mode="bilinear", align_corners=False)
    got = upsample(x, size)
    torch.testing.assert_close(got, ref, rtol=1e-5, atol=1e-6)
    cot = torch.randn_like(ref)  # and its gradient
    torch.testing.assert_close(
        torch.autograd.grad((got * cot).sum(), x)[0],
        torch.autograd.grad((ref * cot).sum(), x)[0],
        rtol=1e-5,
        atol=1e-5,
    )


def test_upsample_first_used_in_inference_mode_still_trains():
    from jpseg.train.image import upsample

    with torch.inference_mode():  # the 2D validation caches the matrices of a size first
        upsample(torch.zeros(1, 2, 3, 5), (13, 17))
    x = torch.randn(1, 2, 3, 5, requires_grad=True)
    (grad,) = torch.autograd.grad(upsample(x, (13, 17)).sum(), x)
    ref = torch.nn.functional.interpolate(x, size=(13, 17), mode="bilinear", align_corners=False)
    torch.testing.assert_close(grad, torch.autograd.grad(ref.sum(), x)[0], rtol=1e-5, atol=1e-5)
