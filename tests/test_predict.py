"""Sliding-window inference: window grid, chunking that covers every core vertex once, voting."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from jpseg.points.data import box_points
from jpseg.points.network import JointNet, preset
from jpseg.points.window import (
    WindowSettings,
    plan_chunks,
    sliding_window,
    window_corners,
    window_count,
    window_points,
)


def test_window_corners_cover_the_padded_extent():
    s = WindowSettings()
    c = window_corners(np.array([0.0, 0.0]), np.array([3.0, 1.0]), s)
    xs, ys = np.unique(c[:, 0]), np.unique(c[:, 1])
    # x: from -0.5, the last core must reach 3.5: -0.5 + 0.45 k + 1.5 >= 3.5 -> k = 6 -> 7 positions
    assert np.allclose(xs, -0.5 + 0.45 * np.arange(7))
    # y: span 2.0 -> -0.5 + 0.45 k + 1.5 >= 1.5 -> k = 2 -> 3 positions
    assert np.allclose(ys, -0.5 + 0.45 * np.arange(3))
    tiny = window_corners(np.array([0.0, 0.0]), np.array([0.1, 0.1]), WindowSettings(padding=0.0))
    assert tiny.tolist() == [[0.0, 0.0]]
    assert window_count(np.array([[0, 0, 0], [3, 1, 0]], np.float32), s) == 7 * 3  # counted as listed
    # an absurd extent (a wrong --scale) is counted, not wrapped round to a small int64
    assert window_count(np.array([[0, 0, 0], [4.5e30, 4.5e30, 0]], np.float32), s) > 10**60


def test_window_points_equal_box_points_over_the_whole_scene():
    rng = np.random.default_rng(3)
    s = WindowSettings()
    xyz = rng.uniform([0, 0, 0], [3.0, 2.0, 2.5], (4000, 3)).astype(np.float32)
    corners = window_corners(xyz[:, :2].min(0), xyz[:, :2].max(0), s)
    # points exactly on (and one float32 step inside / outside) the core and margin edges
    edges = []
    for corner in corners[::3]:
        for off in (0.0, 0.75, 0.95):  # centre ± 0, ± half, ± (half + margin)
            for sign in (-1, 1):
                x = np.float32(corner[0] + 0.75 + sign * off)
                for step in (-1, 0, 1):
                    edges.append([x + step * np.spacing(x), corner[1] + 0.75, 1.0])
    edges = np.asarray(edges, np.float32)
    keep = (edges[:, :2] >= xyz[:, :2].min(0)).all(1) & (edges[:, :2] <= xyz[:, :2].max(0)).all(1)
    assert keep.sum() > 30  # (edge points outside the cloud would move the grid)
    xyz = np.concatenate([xyz, edges[keep]])
    xyz = xyz[rng.permutation(len(xyz))]
    seen = 0
    for w, idx, core in window_points(xyz, s):
        ref_idx, ref_core = box_points(xyz, corners[w] + 0.75, 0.75, 0.2)
        assert np.array_equal(idx, ref_idx) and np.array_equal(core, ref_core)  # order included
        seen += 1
    assert seen == len(corners)


def test_chunks_vote_each_core_vertex_once_per_window():
    rng = np.random.default_rng(0)
    xyz = rng.uniform([0, 0, 0], [2.5, 2.0, 2.5], (3000, 3)).astype(np.float32)
    s = WindowSettings(stride=0.75, cover="chunks")
    chunks, windows = plan_chunks(xyz, 256, s, np.random.default_rng(1))
    assert windows == len({c.window for c in chunks})
    corners = window_corners(xyz[:, :2].min(0), xyz[:, :2].max(0), s)
    for w in {c.window for c in chunks}:
        mine = [c for c in chunks if c.window == w]
        assert all(len(c.points) == 256 for c in mine)
        voted = np.concatenate([c.points[c.votes] for c in mine])
        idx, core = box_points(xyz, corners[w] + 0.75, 0.75, 0.2)
        assert np.array_equal(np.sort(voted), np.sort(idx[core]))  # each core vertex exactly once
        assert set(np.concatenate([c.points for c in mine])) == set(idx)  # chunks hold only window points


def test_sliding_window_covers_every_vertex_with_the_lite_network():
    torch.manual_seed(0)
    cfg = preset("lite", ablation="global", num_points=512, scene_points=1024)
    net = JointNet(cfg)
    rng = np.random.default_rng(0)
    xyz = rng.uniform([0, 0, 0], [2.0, 1.2, 2.6], (2500, 3)).astype(np.float32)
    normals = np.tile(np.array([0, 0, 1], np.float32), (len(xyz), 1))
    before = {k: v.clone() for k, v in net.state_dict().items()}
    result = sliding_window(net, xyz, normals, WindowSettings(batch_size=4))
    assert net.training and all(torch.equal(v, before[k]) for k, v in net.state_dict().items())  # untouched
    assert result.stats["uncovered_vertices"] == 0 and (result.votes > 0).all()
    # every vote is one softmax row: the scores of a vertex sum to its vote count
    assert np.allclose(result.scores.sum(axis=1), result.votes, atol=1e-4)
    assert result.labels(xyz).shape == (2500,)
    again = sliding_window(net, xyz, normals, WindowSettings(batch_size=3))
    assert np.allclose(again.scores, result.scores, atol=1e-5)  # same seed, any batch size
    asked = []
    rows = sliding_window(
        net, xyz, lambda idx: asked.append(len(idx)) or normals[idx], WindowSettings(batch_size=4)
    )
    np.testing.assert_array_equal(rows.scores, result.scores)  # the inputs made batch by batch
    # asked a batch at a time: at most batch_size x scene_points rows a call, never the whole table at once
    assert len(asked) > 1 and max(asked) <= 4 * 1024 and np.array_equal(rows.votes, result.votes)


def test_every_window_draws_its_scene_sample_from_a_pool_as_in_training(monkeypatch):
    """Training gives each window a scene sample of its own; inference encodes SCENE_POOL samples
    once and hands each window one of them (not one sample shared by every window)."""
    from jpseg.points import window

    cfg = preset("lite", ablation="global", num_points=128, scene_points=256)
    net = JointNet(cfg)
    xyz = np.random.default_rng(0).uniform([0, 0, 0], [3.0, 3.0, 2.0], (2000, 3)).astype(np.float32)
    folded = net.folded()
    monkeypatch.setattr(JointNet, "folded", lambda self: folded)
    encoded, used = [], []
    encode, forward = folded.encode_scene, folded.forward_window
    monkeypatch.setattr(folded, "encode_scene", lambda x, f: encoded.append(len(x)) or encode(x, f))
    monkeypatch.setattr(
        folded, "forward_window", lambda x, f, scene: used.append(scene.levels[0][0]) or forward(x, f, scene)
    )
    result = sliding_window(
        net, xyz, np.zeros((2000, 3), np.float32), WindowSettings(stride=0.75, batch_size=4)
    )
    assert sum(encoded) == window.SCENE_POOL and max(encoded) <= 4  # the pool, a batch at a time
    samples = torch.cat(used)  # level-0 scene xyz of every window
    assert len(samples) == result.stats["network_inputs"] == 25  # a 5 x 5 grid of windows
    distinct = {tuple(s.flatten()[:6].tolist()) for s in samples}
    assert len(distinct) > len(samples) // 2  # windows see many samples, not one


def test_bf16_windows_are_close_to_float32():
    torch.manual_seed(0)
    cfg = preset("lite", num_points=512, scene_points=1024, image_feature_dim=4)
    net = JointNet(cfg)
    rng = np.random.default_rng(0)
    xyz = rng.uniform([0, 0, 0], [2.0, 1.2, 2.6], (2500, 3)).astype(np.float32)
    feats = rng.normal(size=(2500, cfg.in_channels)).astype(np.float32)
    fp32 = sliding_window(net, xyz, feats, WindowSettings())
    bf16 = sliding_window(net, xyz, feats, WindowSettings(bf16=True))
    assert np.allclose(bf16.scores.sum(axis=1), bf16.votes, atol=1e-3)
    assert 0 < np.abs(bf16.scores - fp32.scores).max() < 0.05  # bfloat16 rounding, nothing worse
    assert (bf16.labels(xyz) == fp32.labels(xyz)).mean() > 0.95


def test_uncovered_vertices_take_the_nearest_label():
    from jpseg.points.window import WindowScores

    scores = np.zeros((3, 20), np.float32)
    scores[0, 4] = 1
    votes = np.array([1, 0, 0])
    xyz = np.array([[0, 0, 0], [0.1, 0, 0], [5, 5, 5]], np.float32)
    assert WindowScores(scores, votes, {}).labels(xyz).tolist() == [4, 4, 4]


@pytest.mark.parametrize("n", [1, 7])
def test_scene_smaller_than_the_network_input(n):
    cfg = preset("lite", ablation="normal", num_points=64, scene_points=64)
    xyz = np.random.default_rng(n).uniform(0, 0.3, (n, 3)).astype(np.float32)
    result = sliding_window(JointNet(cfg), xyz, np.zeros((n, 3), np.float32))
    assert result.stats["uncovered_vertices"] == 0


def test_interpolate_mode_runs_one_input_per_window_and_covers_everything():
    rng = np.random.default_rng(2)
    xyz = rng.uniform([0, 0, 0], [2.5, 2.0, 2.5], (3000, 3)).astype(np.float32)
    s = WindowSettings(stride=0.75, cover="interpolate")
    chunks, windows = plan_chunks(xyz, 256, s, np.random.default_rng(1))
    assert len(chunks) == windows
    corners = window_corners(xyz[:, :2].min(0), xyz[:, :2].max(0), s)
    for c in chunks:
        idx, core = box_points(xyz, corners[c.window] + 0.75, 0.75, 0.2)
        covered = np.concatenate([c.points[c.votes], c.targets])
        assert np.array_equal(np.sort(covered), np.sort(idx[core]))  # each core vertex once
    cfg = preset("lite", ablation="normal", num_points=256, scene_points=512)
    result = sliding_window(JointNet(cfg), xyz, np.zeros((3000, 3), np.float32), s)
    assert result.stats["uncovered_vertices"] == 0
    assert np.allclose(result.scores.sum(axis=1), result.votes, atol=1e-4)  # interpolated rows sum to 1


def test_confidence_is_the_winning_class_mean_probability_and_uncovered_take_the_nearest():
    from jpseg.points.window import WindowScores

    xyz = np.array([[0, 0, 0], [0.1, 0, 0], [5, 0, 0]], np.float32)
    scores = np.zeros((3, 20), np.float32)
    scores[0, 3], scores[0, 4] = 1.6, 0.4  # two votes: 0.8 and 0.2 on average
    scores[2, 5], scores[2, 6] = 0.4, 0.35  # one vote
    result = WindowScores(scores, np.array([2, 0, 1]), {})
    np.testing.assert_allclose(result.confidence(xyz), [0.8, 0.8, 0.4], rtol=1e-6)  # vertex 1 from vertex 0
    assert result.labels(xyz).tolist() == [3, 3, 5]


def test_labelled_ply_round_trips_confidence_and_colorize_darkens_the_unsure(tmp_path):
    from jpseg.classes import palette_colors
    from jpseg.colorize import display_colors
    from jpseg.io.mesh import read_mesh, write_labelled_ply

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    labels = np.array([1, 5, 5])
    write_labelled_ply(tmp_path / "l.ply", v, np.array([[0, 1, 2]]), labels, np.array([1.0, 0.5, 0.0]))
    mesh = read_mesh(tmp_path / "l.ply")
    np.testing.assert_array_equal(mesh.labels, labels)
    np.testing.assert_array_equal(mesh.confidence, [1.0, 0.5, 0.0])
    shaded = display_colors(mesh, confidence=True).astype(int)
    full = palette_colors(labels).astype(int)
    np.testing.assert_allclose(shaded, np.round(full * np.array([1.0, 0.575, 0.15])[:, None]), atol=1)
    assert (display_colors(mesh) == palette_colors(labels)).all()


def test_blended_scores_mix_the_mean_probabilities_and_keep_a_lone_networks():
    """Hand-computed: vertex 0 seen by both (a's mean 0.6/0.4 over 2 votes, b's 0.2/0.8): 0.75·a +
    0.25·b; vertex 1 seen by b alone and vertex 2 by a alone take that network's; vertex 3 by none
    stays uncovered."""
    from jpseg.points.window import WindowScores

    def pair():
        a = np.array([[1.2, 0.8], [0, 0], [0.1, 0.9], [0, 0]], np.float32)
        b = np.array([[0.2, 0.8], [0.7, 0.3], [0, 0], [0, 0]], np.float32)
        return WindowScores(a, np.array([2, 0, 1, 0]), {"w": 1}), WindowScores(b, np.array([1, 1, 0, 0]), {})

    a, b = pair()
    mix = a.blend_in(b, 0.25)
    expected = [[0.75 * 0.6 + 0.25 * 0.2, 0.75 * 0.4 + 0.25 * 0.8], [0.7, 0.3], [0.1, 0.9], [0, 0]]
    np.testing.assert_allclose(mix.probabilities(), expected, rtol=1e-6)
    assert mix.votes.tolist() == [1, 1, 1, 0] and mix.stats == {"w": 1}
    assert mix.scores is a.scores  # (in place: no third (N, 20) array)
    a, b = pair()
    np.testing.assert_allclose(a.blend_in(b, 1.0).probabilities()[:3], [[0.2, 0.8], [0.7, 0.3], [0.1, 0.9]])


def test_rotations_label_the_scene_turned_in_equal_steps_normals_alike(monkeypatch):
    """--rotations 4: every network input is the scene turned by 0, 90, 180 or 270 degrees about
    its xy centre, normals turned alike, and each turn's windows vote (votes = the sum over the
    four turned scenes of the windows whose core holds the vertex)."""
    from scipy.spatial import cKDTree

    cfg = preset("lite", ablation="global", num_points=128, scene_points=256)
    net = JointNet(cfg)
    rng = np.random.default_rng(5)
    xyz = rng.uniform([1.0, -2.0, 0.0], [4.0, 0.5, 2.0], (1500, 3)).astype(np.float32)
    xyz[:2] = [[1.0, -2.0, 0.0], [4.0, 0.5, 2.0]]  # (the bounding box's corners)
    normals = rng.normal(size=(1500, 3)).astype(np.float32)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    folded = net.folded()
    monkeypatch.setattr(JointNet, "folded", lambda self: folded)
    seen, forward = [], folded.forward_window
    monkeypatch.setattr(
        folded,
        "forward_window",
        lambda x, f, scene: seen.append((x.clone(), f.clone())) or forward(x, f, scene),
    )
    result = sliding_window(net, xyz, normals, WindowSettings(stride=0.75, batch_size=4, rotations=4))
    centre = np.array([2.5, -0.75, 0.0])  # the xy bounding box's centre, by hand
    turns = [np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]]), np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])]
    turns += [turns[1] @ turns[1], turns[1] @ turns[1] @ turns[1]]
    tree, used = cKDTree(xyz), set()
    for x, f in seen:
        x, f = x.reshape(-1, 3).numpy(), f.reshape(-1, 3).numpy()
        matches = []
        for k, rot in enumerate(turns):
            dist, idx = tree.query((x - centre) @ rot + centre)  # turned back (rot.T's inverse)
            if dist.max() < 1e-4:
                matches.append(k)
                np.testing.assert_allclose(f, normals[idx] @ rot.T, atol=1e-5)
        assert len(matches) == 1  # one turn per batch (each turn's windows run on their own)
        used.add(matches[0])
    assert used == {0, 1, 2, 3} and result.stats["rotations"] == 4
    expected = np.zeros(len(xyz), int)
    for rot in turns:
        for _, idx, core in window_points(
            ((xyz - centre) @ rot.T + centre).astype(np.float32), WindowSettings(stride=0.75)
        ):
            expected[idx[core]] += 1
    np.testing.assert_array_equal(result.votes, expected)
