"""Back-projection: the sparse map against brute-force and dense references, and the stage."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
import torch.nn.functional as F
from click.testing import CliRunner
from helpers import dense_view_sums

from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.image.accumulate import (
    VertexAccumulator,
    axis_taps,
    cell_ranges,
    vertex_passes,
)
from jpseg.image.network import NetworkConfig, build_network
from jpseg.io.layout import FEATURES_JSON, features_dir, predictions_2d_dir, views_dir
from jpseg.io.mesh import ply_fields, write_ply
from jpseg.io.scannet import scene_from_path
from jpseg.render.raycast import RayCaster
from jpseg.stages.backproject import labels_from_probs, run
from jpseg.stages.options import BackprojectOptions
from jpseg.weights import save_weights

W, H = 16, 12
K = np.array([[8.0, 0, 7.5], [0, 8.0, 5.5], [0, 0, 1]])

# a flat quad at z = 2 facing the camera, a small triangle hidden behind it at z = 3, and a
# vertex no face uses
QUAD_VERTICES = np.array(
    [[-1, -1, 2], [1, -1, 2], [1, 1, 2], [-1, 1, 2], [-0.2, -0.2, 3], [0.2, -0.2, 3], [0, 0.2, 3], [5, 5, 5]],
    dtype=np.float32,
)
QUAD_FACES = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]], dtype=np.int64)


def hand_feature_map() -> torch.Tensor:
    """(3, 3, 4) features: channel 0 = column + 1, channel 1 = row + 1, channel 2 = (row·col) % 3."""
    rows, cols = np.mgrid[0:3, 0:4].astype(np.float32)
    return torch.from_numpy(np.stack([cols + 1, rows + 1, (rows * cols) % 3]))


def bilinear_at(features: np.ndarray, i: int, j: int, out_h: int, out_w: int) -> np.ndarray:
    """One pixel of ``F.interpolate(..., mode="bilinear", align_corners=False)``, by hand."""
    _, h, w = features.shape

    def axis(p: int, n_in: int, n_out: int) -> tuple[int, int, float]:
        src = max((p + 0.5) * n_in / n_out - 0.5, 0.0)
        lo = min(int(math.floor(src)), n_in - 1)
        hi = min(lo + 1, n_in - 1)
        return lo, hi, src - lo if hi > lo else 0.0

    y0, y1, ly = axis(i, h, out_h)
    x0, x1, lx = axis(j, w, out_w)
    return (1 - ly) * ((1 - lx) * features[:, y0, x0] + lx * features[:, y0, x1]) + ly * (
        (1 - lx) * features[:, y1, x0] + lx * features[:, y1, x1]
    )


def brute_force(
    triangle: np.ndarray, bary: np.ndarray, faces: np.ndarray, features: np.ndarray, num_vertices: int
) -> np.ndarray:
    """Per-pixel loop: upsample, L2-normalise, add bary·feature to the three vertices."""
    out = np.zeros((num_vertices, features.shape[0]))
    for i in range(triangle.shape[0]):
        for j in range(triangle.shape[1]):
            t = triangle[i, j]
            if t < 0:
                continue
            f = bilinear_at(features.astype(np.float64), i, j, *triangle.shape)
            f = f / max(np.linalg.norm(f), 1e-12)
            for k in range(3):
                out[faces[t, k]] += bary[i, j, k] * f
    return out


def test_hand_bilinear_matches_torch() -> None:
    feats = hand_feature_map()
    up = F.interpolate(feats[None], size=(H, W), mode="bilinear", align_corners=False)[0].numpy()
    for i, j in [(0, 0), (5, 7), (11, 15), (3, 12)]:
        np.testing.assert_allclose(bilinear_at(feats.numpy(), i, j, H, W), up[:, i, j], atol=1e-6)


def test_two_triangles_head_on_equal_brute_force_and_hidden_vertex_is_zero() -> None:
    hits = RayCaster(QUAD_VERTICES, QUAD_FACES).cast(K, np.eye(4), W, H)
    assert set(np.unique(hits.triangle)) == {-1, 0, 1}  # the hidden triangle is never hit
    feats = hand_feature_map()
    acc = VertexAccumulator(len(QUAD_VERTICES), QUAD_FACES, 3, 2)
    seen = acc.add(hits.triangle, hits.bary, feats)
    assert seen == 4
    expected = brute_force(hits.triangle, hits.bary, QUAD_FACES, feats.numpy(), len(QUAD_VERTICES))
    np.testing.assert_allclose(acc.features, expected, rtol=1e-5, atol=1e-6)
    features, _, counts = acc.result()
    unit = expected[:4] / np.linalg.norm(expected[:4], axis=1, keepdims=True)
    np.testing.assert_allclose(features[:4].astype(np.float64), unit, atol=1e-3)
    assert features.dtype == np.float16 and features.shape == (8, 3)
    np.testing.assert_array_equal(features[4:], 0)
    np.testing.assert_array_equal(counts, [1, 1, 1, 1, 0, 0, 0, 0])
    acc.add(hits.triangle, hits.bary, feats)
    np.testing.assert_array_equal(acc.counts, [2, 2, 2, 2, 0, 0, 0, 0])
    np.testing.assert_allclose(acc.features, 2 * expected, rtol=1e-5, atol=1e-6)


def random_view(
    rng: np.random.Generator, height: int, width: int, num_faces: int
) -> tuple[np.ndarray, np.ndarray]:
    triangle = rng.integers(-1, num_faces, size=(height, width))
    # contiguous patches of one triangle, as real renders have, plus scattered misses
    triangle = np.repeat(np.repeat(triangle[::3, ::3], 3, 0), 3, 1)[:height, :width]
    bary = rng.random((height, width, 3)).astype(np.float32)
    bary /= bary.sum(-1, keepdims=True)
    return triangle, bary


@pytest.mark.parametrize("size", [(48, 64, 12, 16), (50, 70, 13, 18), (7, 9, 3, 3), (30, 40, 30, 40)])
def test_sparse_map_equals_dense_reference(size: tuple[int, int, int, int]) -> None:
    height, width, low_h, low_w = size
    rng = np.random.default_rng(height)
    faces = rng.integers(0, 300, size=(400, 3))
    triangle, bary = random_view(rng, height, width, len(faces))
    feats = torch.from_numpy(rng.normal(size=(16, low_h, low_w)).astype(np.float32))
    acc = VertexAccumulator(300, faces, 16, 1)
    acc.add(triangle, bary, feats)
    dense = dense_view_sums(triangle, bary, faces, feats, 300)
    scale = np.abs(dense).max()
    assert np.abs(acc.features - dense).max() <= 1e-5 * scale
    touched = np.zeros(300, bool)
    touched[faces[triangle[triangle >= 0]].ravel()] = True
    np.testing.assert_array_equal(acc.counts, touched.astype(np.int32))


def test_vertex_ranges_summed_pass_by_pass_equal_one_pass_exactly() -> None:
    rng = np.random.default_rng(7)
    faces = rng.integers(0, 300, size=(400, 3))
    views = [random_view(rng, 30, 40, len(faces)) for _ in range(3)]
    maps = [(torch.randn(16, 8, 10), torch.rand(4, 8, 10)) for _ in views]
    whole = VertexAccumulator(300, faces, 16, 4)
    parts = [VertexAccumulator(300, faces, 16, 4, lo, hi) for lo, hi in [(0, 101), (101, 250), (250, 300)]]
    for (triangle, bary), (feats, probs) in zip(views, maps, strict=True):
        seen = whole.add(triangle, bary, feats, probs)
        assert sum(p.add(triangle, bary, feats, probs) for p in parts) == seen
    for got, want in zip(
        (np.concatenate(x) for x in zip(*(p.result() for p in parts), strict=True)),
        whole.result(),
        strict=True,
    ):
        np.testing.assert_array_equal(got, want)  # bit for bit: each vertex sums the same terms in order
    with pytest.raises(ValueError, match="not within"):
        VertexAccumulator(300, faces, 16, 4, 200, 301)


def test_vertex_passes_cover_the_mesh_within_the_budget() -> None:
    assert vertex_passes(10, 276, 4 * 276 * 4) == [(0, 4), (4, 8), (8, 10)]
    assert vertex_passes(10, 276) == [(0, 10)]
    assert vertex_passes(0, 276) == [(0, 0)]


def test_cell_ranges_hold_the_pixels_that_read_each_cell() -> None:
    # 10 pixels from 4 features (scale 0.4): sources -0.3→0 (clamped), 0.1, 0.5, 0.9, 1.3, 1.7, 2.1,
    # 2.5, 2.9, 3.3 → floors 0 0 0 0 1 1 2 2 2 3 (the last clamped to the final feature)
    np.testing.assert_array_equal(axis_taps(10, 4).lo, [0, 0, 0, 0, 1, 1, 2, 2, 2, 3])
    np.testing.assert_array_equal(cell_ranges(10, 4), [0, 4, 6, 9, 10])
    np.testing.assert_array_equal(cell_ranges(5, 5), [0, 1, 2, 3, 4, 5])


def test_repeated_vertices_are_summed_not_overwritten() -> None:
    # every pixel sees triangle 0 with the same constant unit feature: the raw sums must be the
    # sums of the barycentric weights (the original's buffered += kept only one pixel's share)
    rng = np.random.default_rng(2)
    triangle = np.zeros((12, 16), dtype=np.int64)
    bary = rng.random((12, 16, 3)).astype(np.float32)
    faces = np.array([[0, 1, 2]])
    feats = torch.zeros(2, 3, 4)
    feats[0] = 3.0
    acc = VertexAccumulator(3, faces, 2, 1)
    acc.add(triangle, bary, feats)
    np.testing.assert_allclose(acc.features[:, 0], bary.reshape(-1, 3).sum(0), rtol=1e-5)
    np.testing.assert_allclose(acc.features[:, 1], 0, atol=1e-9)


def test_probabilities_are_barycentric_averages() -> None:
    rng = np.random.default_rng(3)
    faces = rng.integers(0, 50, size=(60, 3))
    triangle, bary = random_view(rng, 24, 32, len(faces))
    probs = torch.tensor([0.1, 0.6, 0.3])[:, None, None].expand(3, 6, 8)
    acc = VertexAccumulator(50, faces, 4, 3)
    acc.add(triangle, bary, torch.rand(4, 6, 8), probs)
    _, prob, counts = acc.result()
    seen = counts > 0
    np.testing.assert_allclose(
        prob[seen].astype(np.float32), np.tile([0.1, 0.6, 0.3], (seen.sum(), 1)), atol=1e-3
    )
    np.testing.assert_array_equal(prob[~seen], 0)


def test_labels_from_probs_fill_unseen_vertices_from_the_nearest_seen_one() -> None:
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0.9, 0, 0], [0.1, 0, 0]], dtype=np.float32)
    probs = np.zeros((4, 20), np.float16)
    probs[0, 0] = 1  # index 0 = wall (nyu40 1)
    probs[1, 3] = 1  # index 3 = bed (nyu40 4)
    counts = np.array([1, 2, 0, 0])
    np.testing.assert_array_equal(labels_from_probs(vertices, probs, counts), [1, 4, 4, 1])
    np.testing.assert_array_equal(labels_from_probs(vertices, probs, np.zeros(4)), [0, 0, 0, 0])


# --- the stage, on a hand-written view set -----------------------------------------------------


def make_scene(tmp_path, views: bool = True):
    """A scene folder with the quad mesh and (optionally) a 2-view set under ``tmp_path/out``."""
    from jpseg.io.layout import VIEWS_JSON
    from jpseg.io.mesh import read_mesh
    from jpseg.render.images import ViewImages
    from jpseg.render.options import RenderOptions
    from jpseg.render.views import FORMAT_VERSION, write_view
    from jpseg.stages.render import render_stamp

    folder = tmp_path / "data" / "scene1000_00"
    folder.mkdir(parents=True)
    mesh = folder / "scene1000_00_vh_clean_2.ply"
    v = QUAD_VERTICES
    colors = np.full((len(v), 3), 128, np.uint8)
    write_ply(
        mesh,
        ply_fields(v, colors),
        faces=QUAD_FACES,
    )
    scene = scene_from_path(folder)
    root = tmp_path / "out"
    if views:
        out = views_dir(root, scene.id, "synthetic")
        rng = np.random.default_rng(0)
        names = ["000000", "000001"]
        for n in names:
            image = ViewImages(
                rng.integers(0, 255, (H, W, 3), dtype=np.uint8), np.zeros((H, W), np.uint16), None
            )
            write_view(out, n, np.eye(4), image)
        meta = {
            "format": FORMAT_VERSION,
            "scene_id": scene.id,
            "source": "synthetic",
            "num_vertices": len(v),
            "width": W,
            "height": H,
            "intrinsic": K.tolist(),
            "label_images": False,
            "views": [{"name": n} for n in names],
        }
        (out / VIEWS_JSON).write_text(json.dumps(meta))
        render_stamp(scene, read_mesh(mesh), RenderOptions(width=W, height=H)).write(out)
    return scene, root


def make_weights(path, image_size=(16, 12)) -> None:
    torch.manual_seed(0)
    config = NetworkConfig(aspp_channels=16, decoder_channels=16, low_level_channels=8)
    model = build_network(config)
    save_weights(
        path, model.state_dict(), "image", {"network": config.to_dict(), "image_size": list(image_size)}
    )


def test_stage_writes_features_skips_reruns_and_labels(tmp_path) -> None:
    scene, root = make_scene(tmp_path)
    weights = tmp_path / "w.safetensors"
    make_weights(weights)
    first = run(scene, root, BackprojectOptions(weights=weights, labels=True))
    out = features_dir(root, scene.id, "synthetic")
    feats = np.load(out / "features.npy")
    counts = np.load(out / "counts.npy")
    probs = np.load(out / "probs.npy")
    assert feats.shape == (8, 256) and feats.dtype == np.float16
    assert probs.shape == (8, 20) and probs.dtype == np.float16
    np.testing.assert_array_equal(counts, [2, 2, 2, 2, 0, 0, 0, 0])
    np.testing.assert_allclose(np.linalg.norm(feats[:4].astype(np.float32), axis=1), 1, atol=2e-3)
    np.testing.assert_array_equal(feats[4:], 0)
    meta = json.loads((out / "features.json").read_text())
    assert meta["stats"]["views"] == 2 and meta["stats"]["seen_vertices"] == 4
    assert not first.skipped and first.stats["coverage"] == 0.5
    labels = (predictions_2d_dir(root) / "scene1000_00.txt").read_text().split()
    assert len(labels) == 8
    mtime = (out / "features.npy").stat().st_mtime_ns
    again = run(scene, root, BackprojectOptions(weights=weights))
    assert again.skipped and (out / "features.npy").stat().st_mtime_ns == mtime
    forced = run(scene, root, BackprojectOptions(weights=weights), force=True)
    assert not forced.skipped
    np.testing.assert_array_equal(np.load(out / "features.npy"), feats)


def test_a_mesh_too_large_for_one_pass_gives_the_same_files(tmp_path, monkeypatch) -> None:
    scene, root = make_scene(tmp_path)
    weights = tmp_path / "w.safetensors"
    make_weights(weights)
    run(scene, root, BackprojectOptions(weights=weights))
    out = features_dir(root, scene.id, "synthetic")
    files = {f: (out / f).read_bytes() for f in ("features.npy", "probs.npy", "counts.npy")}
    budget = 3 * (256 + 20) * 4  # three vertices a pass: 8 vertices in three passes
    monkeypatch.setattr("jpseg.stages.backproject.vertex_passes", lambda n, c: vertex_passes(n, c, budget))
    again = run(scene, root, BackprojectOptions(weights=weights), force=True)
    assert again.stats["vertex_passes"] == 3 and again.stats["seen_vertices"] == 4
    assert json.loads((out / FEATURES_JSON).read_text())["stats"]["vertex_passes"] == 3
    assert {f: (out / f).read_bytes() for f in files} == files


def test_scene_without_views_says_render_first(tmp_path) -> None:
    scene, root = make_scene(tmp_path, views=False)
    weights = tmp_path / "w.safetensors"
    make_weights(weights)
    with pytest.raises(InputError, match="jpseg render"):
        run(scene, root, BackprojectOptions(weights=weights))
    result = CliRunner().invoke(
        cli, ["backproject", str(scene.folder), "--weights", str(weights), "--out", str(root)]
    )
    assert result.exit_code == 1
    assert "jpseg render" in result.output and "Traceback" not in result.output


def test_corrupt_and_wrong_kind_weights_give_one_line_errors(tmp_path) -> None:
    scene, root = make_scene(tmp_path)
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(b"\x10\x00\x00\x00\x00\x00\x00\x00{not json at all")
    points = tmp_path / "points.safetensors"
    save_weights(points, {"w": torch.zeros(2)}, "points", {})
    diverged = tmp_path / "diverged.safetensors"  # a training gone to NaN: refused, not run
    save_weights(
        diverged, {"w": torch.tensor([0.5, float("nan")]), "n": torch.zeros(2, dtype=torch.long)}, "image", {}
    )
    for path, message in [
        (corrupt, "safetensors"),
        (points, "'points' weights"),
        (diverged, "tensor 'w' holds NaN or infinite values"),
    ]:
        result = CliRunner().invoke(
            cli, ["backproject", str(scene.folder), "--weights", str(path), "--out", str(root)]
        )
        assert result.exit_code == 1, result.output
        lines = [line for line in result.output.splitlines() if line.strip()]
        assert len(lines) == 1 and message in lines[0] and str(path) in lines[0]


def test_adapted_batchnorm_holds_the_statistics_of_the_images_it_saw() -> None:
    """After adaptation the first BatchNorm's running mean and variance are those of the first
    convolution's outputs over the images (the mean over batches of each batch's statistics), the
    weights are untouched, and the model is back in eval mode."""
    from jpseg.image.network import adapt_batchnorm

    torch.manual_seed(0)
    model = build_network(NetworkConfig(aspp_channels=16, decoder_channels=16, low_level_channels=8)).eval()
    weights = {
        k: v.clone() for k, v in model.state_dict().items() if "running" not in k and "num_batches" not in k
    }
    images = torch.randint(0, 256, (4, 3, 24, 32), dtype=torch.uint8)
    conv, norm = model.low[0][0], model.low[0][1]
    with torch.no_grad():
        out = [conv(model.normalise_input(images[b : b + 2])) for b in (0, 2)]
    means = [o.mean(dim=(0, 2, 3)) for o in out]
    variances = [o.var(dim=(0, 2, 3), unbiased=True) for o in out]
    adapt_batchnorm(model, [images[:2], images[2:]])
    assert not model.training
    torch.testing.assert_close(norm.running_mean, (means[0] + means[1]) / 2, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(norm.running_var, (variances[0] + variances[1]) / 2, rtol=1e-5, atol=1e-6)
    for k, v in model.state_dict().items():
        if k in weights:
            torch.testing.assert_close(v, weights[k], rtol=0, atol=0)


def test_adapted_features_are_their_own_stage_output_and_point_weights_carry_the_choice(tmp_path) -> None:
    """``--adapt-bn`` gives other features, says so in the stamp (so plain features are not reused
    for it, nor it for them), and the pipeline a training records from such features asks predict
    for it again; features without it keep the stamp they always had."""
    from jpseg.provenance import features_pipeline, resolve_pipeline

    scene, root = make_scene(tmp_path)
    weights = tmp_path / "w.safetensors"
    make_weights(weights)
    out = features_dir(root, scene.id, "synthetic")
    run(scene, root, BackprojectOptions(weights=weights))
    plain = np.load(out / "features.npy")
    assert "adapt_bn" not in json.loads((out / "stamp.json").read_text())["settings"]
    adapted = run(scene, root, BackprojectOptions(weights=weights, adapt_bn=True))
    assert not adapted.skipped and adapted.redone
    assert not np.array_equal(np.load(out / "features.npy")[:4], plain[:4])
    made = features_pipeline(root, scene.id, "synthetic")
    assert made["features"]["adapt_bn"] is True
    assert run(scene, root, BackprojectOptions(weights=weights, adapt_bn=True)).skipped
    assert not run(scene, root, BackprojectOptions(weights=weights)).skipped  # back to plain: redone
    np.testing.assert_array_equal(np.load(out / "features.npy"), plain)
    meta = {"training": {"pipeline": {**made, "image_weights": {"name": weights.name, "sha256": None}}}}
    pipeline = resolve_pipeline(meta, True, tmp_path / "points.safetensors", image_weights=weights)
    assert pipeline.adapt_bn
    del meta["training"]["pipeline"]["features"]["adapt_bn"]
    assert not resolve_pipeline(meta, True, tmp_path / "points.safetensors", image_weights=weights).adapt_bn
