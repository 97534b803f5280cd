"""Training samples of the joint network on a generated ScanNet-layout room: normals, the 70 % rule,
the zero-weight margin, class weights, windows, features."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from helpers import FLOOR, write_room

from jpseg.classes import IGNORE_INDEX, nyu40_to_index
from jpseg.errors import InputError
from jpseg.geometry import vertex_normals
from jpseg.io.layout import features_dir
from jpseg.io.scannet import scene_from_path
from jpseg.io.stamp import Stamp, file_record, mesh_counts
from jpseg.points import data
from jpseg.points.network import preset


def test_vertex_normals_area_weighted_and_nan_safe():
    # two triangles sharing vertex 0: a big one in the z=0 plane, a small one in the x=0 plane
    v = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0.1, 0], [0, 0, 0.1], [5, 5, 5]], np.float32)
    f = np.array([[0, 1, 2], [0, 3, 4], [5, 5, 5]])  # the last face is degenerate
    n = vertex_normals(v, f)
    # vertex 0: cross products (0,0,4) and (0.01,0,0) → normalised (0.0025, 0, 1)
    expected = np.array([0.01, 0, 4.0]) / np.linalg.norm([0.01, 0, 4.0])
    np.testing.assert_allclose(n[0], expected, rtol=1e-6)
    np.testing.assert_allclose(n[1], [0, 0, 1])
    np.testing.assert_allclose(n[3], [1, 0, 0])
    assert (n[5] == 0).all() and np.isfinite(n).all()
    assert (vertex_normals(v, np.zeros((0, 3))) == 0).all()  # a point cloud


def test_load_scene_normals_point_into_the_room(tmp_path):
    ref = scene_from_path(write_room(tmp_path))
    scene = data.load_scene(ref, preset("lite", ablation="global"))
    floor = scene.labels == nyu40_to_index(np.array([FLOOR]))[0]
    assert len(scene.xyz) == len(scene.labels) == len(scene.normals)
    assert np.abs(np.abs(scene.normals[floor][:, 2]) - 1).max() < 0.05
    assert scene.features is None


@pytest.fixture(scope="module")
def synth_scene(tmp_path_factory):
    """One coarse scene from ``jpseg synth`` (unannotated segments, clutter, real ScanNet files)."""
    from jpseg.synth import SynthSettings, generate_dataset

    root = tmp_path_factory.mktemp("synth")
    generate_dataset(root, SynthSettings(1, seed=0, spacing=0.1, frames=5))
    return scene_from_path(root / "scans" / "scene1000_00")


@pytest.mark.parametrize("source", ["room", "synth"])
def test_seventy_percent_rule_and_zero_weight_margin(source, tmp_path, request):
    if source == "synth":
        ref = request.getfixturevalue("synth_scene")
    else:
        ref = scene_from_path(write_room(tmp_path, unlabelled_half=True))
    scene = data.load_scene(ref, preset("lite", ablation="global"))
    cfg = data.SampleConfig()
    annotated = scene.labels != IGNORE_INDEX
    retried = 0
    for seed in range(40):
        sub = data.choose_subvolume(scene.xyz, scene.labels, np.random.default_rng(seed), cfg)
        d = np.abs(scene.xyz[:, :2] - sub.centre)
        in_box = np.flatnonzero((d <= 0.95).all(1))
        np.testing.assert_array_equal(sub.points, in_box)
        np.testing.assert_array_equal(sub.core, (d[in_box] <= 0.75).all(1))
        share = (annotated[sub.points] & sub.core).sum() / len(sub.points)
        assert share == pytest.approx(sub.share)
        assert sub.share >= 0.7 or sub.tries == cfg.tries
        retried += sub.tries > 1
    if source == "room":
        assert retried > 0  # the unannotated half really does make tries fail
    # an entirely unannotated scene: every try fails and the tenth is used
    blank = replace(scene, labels=np.full_like(scene.labels, IGNORE_INDEX))
    assert data.choose_subvolume(blank.xyz, blank.labels, np.random.default_rng(0), cfg).tries == 10


def test_make_sample_weights_margin_and_dropout(tmp_path):
    ref = scene_from_path(write_room(tmp_path))
    net = preset("lite", ablation="global", num_points=2048, scene_points=1024)
    scene = data.load_scene(ref, net)
    weights = data.class_weights(data.label_counts([scene]))
    cfg = data.SampleConfig(rotate=False, max_dropout=0.0)
    rng = np.random.default_rng(3)
    s = data.make_sample(scene, net, cfg, weights, rng)
    sub = data.choose_subvolume(scene.xyz, scene.labels, np.random.default_rng(3), cfg)  # same draws
    assert s.xyz.shape == (2048, 3) and s.feats.shape == (2048, 3) and s.scene_xyz.shape == (1024, 3)
    d = np.abs(s.xyz[:, :2] - sub.centre)
    core = (d <= 0.75).all(1)
    assert (d <= 0.95 + 1e-6).all()
    assert (s.weights[~core] == 0).all() and (~core).any()
    np.testing.assert_allclose(s.weights[core], weights[s.labels[core]])
    # with dropout, dropped points copy the first point and weigh nothing
    s2 = data.make_sample(scene, net, replace(cfg, max_dropout=0.875), weights, np.random.default_rng(5))
    replay = np.random.default_rng(5)  # the draws of make_sample, in its order
    sub2 = data.choose_subvolume(scene.xyz, scene.labels, replay, cfg)
    pick = sub2.points[replay.integers(len(sub2.points), size=2048)]
    ratio = replay.uniform(0, 0.875)
    dropped = replay.random(2048) <= ratio
    assert 0 < dropped.sum() < 2048
    np.testing.assert_array_equal(s2.xyz[dropped], np.broadcast_to(scene.xyz[pick[0]], (dropped.sum(), 3)))
    assert (s2.weights[dropped] == 0).all()
    np.testing.assert_array_equal(s2.xyz[~dropped], scene.xyz[pick[~dropped]])


def test_rotation_keeps_distances_and_rotates_normals():
    rng = np.random.default_rng(0)
    xyz = rng.random((50, 3)).astype(np.float32)
    nrm = np.tile(np.array([[1.0, 0, 0]], np.float32), (50, 1))
    r, n = data.rotate_z(xyz, np.pi / 2, nrm)
    np.testing.assert_allclose(np.linalg.norm(r[0] - r[1]), np.linalg.norm(xyz[0] - xyz[1]), rtol=1e-5)
    np.testing.assert_allclose(n[0], [0, 1, 0], atol=1e-6)
    np.testing.assert_allclose(r[:, 2], xyz[:, 2])


def test_class_weights_formula():
    w = data.class_weights(np.array([3, 1] + [0] * 18))
    np.testing.assert_allclose(w[:3], [1 / np.log(1.95), 1 / np.log(1.45), 1 / np.log(1.2)], rtol=1e-6)


def test_image_features_are_read_and_checked(tmp_path):
    ref = scene_from_path(write_room(tmp_path))
    net = preset("lite", ablation="full", image_feature_dim=8)
    with pytest.raises(InputError, match="backproject"):
        data.load_scene(ref, net, tmp_path / "out")
    fdir = features_dir(tmp_path / "out", ref.id, "synthetic")
    fdir.mkdir(parents=True)
    n = len(data.load_scene(ref, preset("lite", ablation="global")).xyz)
    np.save(fdir / "features.npy", np.ones((n - 1, 8), np.float16))
    with pytest.raises(InputError, match="shape"):
        data.load_scene(ref, net, tmp_path / "out")
    feats = np.random.default_rng(0).random((n, 8)).astype(np.float16)
    np.save(fdir / "features.npy", feats)
    with pytest.raises(InputError, match="no back-projection stamp"):
        data.load_scene(ref, net, tmp_path / "out")
    mesh = ref.read_mesh()
    Stamp("backproject", 3, inputs={"mesh": file_record(ref.mesh_path)}, mesh=mesh_counts(mesh)).write(fdir)
    scene = data.load_scene(ref, net, tmp_path / "out")
    pf = scene.point_features(np.array([0, 5]), net)
    assert pf.shape == (2, 11)
    np.testing.assert_array_equal(pf[:, 3:], feats[[0, 5]].astype(np.float32))
