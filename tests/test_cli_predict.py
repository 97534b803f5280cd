"""`jpseg predict` end to end with small random networks: outputs, coverage, odd meshes, resume."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import grid_mesh, write_box_room, write_scannet_scene

from jpseg.cli.main import cli
from jpseg.io.benchmark import read_labels
from jpseg.io.mesh import ply_fields, read_mesh, write_ply
from jpseg.weights import BUNDLED_POINTS, bundled_weights, save_weights

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "scene1000_00"


@pytest.fixture
def weights(geometry_weights):
    """(conftest's tiny network without image features)"""
    return geometry_weights


def run(*args):
    """``jpseg predict ARGS`` with a coarse stride, to keep the tests fast."""
    return CliRunner().invoke(cli, ["predict", "--stride", "1.0", *[str(a) for a in args]])


@pytest.mark.parametrize("kind", ["room", "tall", "wall", "nocolor", "cloud"])
def test_bare_meshes_get_a_label_per_vertex(tmp_path, weights, kind):
    mesh = tmp_path / "m.ply"
    if kind == "wall":
        v, f, c = grid_mesh(30, 50)
        v = np.stack([v[:, 0], np.zeros(len(v), np.float32), v[:, 1]], 1)  # one 2.9 x 4.9 m wall in x-z
        write_ply(mesh, ply_fields(v), f)
        n = len(v)
    elif kind == "cloud":
        v = np.random.default_rng(0).uniform(0, 2, (800, 3)).astype(np.float32)
        write_ply(mesh, ply_fields(v))
        n = 800
    else:
        n = write_box_room(mesh, height=6.0 if kind == "tall" else 2.6, colors=kind != "nocolor")
    bf16 = kind == "tall"  # one kind runs the bfloat16 network
    res = run(mesh, "--out", tmp_path / "out", "--weights", weights, "--json", *["--bf16"] * bf16)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)["scenes"][0]
    assert summary["uncovered_vertices"] == 0 and summary["num_vertices"] == n
    assert summary["window_settings"]["bf16"] is bf16 and summary["windows"] > 0
    labels = read_labels(tmp_path / "out" / "predictions" / "m.txt", n)
    ply = read_mesh(tmp_path / "out" / "predictions" / "m_labels.ply")
    assert np.array_equal(ply.labels, labels)


def test_y_up_mesh_is_found_y_up_and_converted(tmp_path, weights):
    """A y-up room is taken y-up with no option (one line says why) and labelled as with --up y;
    --up z, given, takes it as it is, with a warning that its floor faces along y."""
    mesh = tmp_path / "y.ply"
    n = write_box_room(mesh, up="y")
    res = run(mesh, "--out", tmp_path / "out", "--weights", weights)
    assert res.exit_code == 0 and "up axis y: its floor faces along y" in res.stderr
    res = run(mesh, "--out", tmp_path / "out2", "--weights", weights, "--up", "y")
    assert res.exit_code == 0 and "up axis" not in res.stderr and "warning" not in res.stderr
    auto, given = (read_labels(tmp_path / o / "predictions" / "y.txt", n) for o in ("out", "out2"))
    np.testing.assert_array_equal(auto, given)
    converted = read_mesh(tmp_path / "out2" / "y" / "y_upy_scale1.ply")
    stamp = (tmp_path / "out2" / "y" / "y_upy_scale1.ply").stat().st_mtime_ns
    assert run(mesh, "--out", tmp_path / "out2", "--weights", weights, "--up", "y").exit_code == 0
    assert (tmp_path / "out2" / "y" / "y_upy_scale1.ply").stat().st_mtime_ns == stamp  # reused, not rewritten
    assert converted.num_vertices == n and np.isclose(
        converted.vertices[:, 2].max() - converted.vertices[:, 2].min(), 2.6, atol=0.06
    )
    res = run(mesh, "--out", tmp_path / "out3", "--weights", weights, "--up", "z")
    assert res.exit_code == 0 and "faces along y, not z" in res.stderr


def test_a_mesh_wound_inside_out_is_flipped_and_labelled_as_the_right_one(tmp_path, weights):
    """Normals follow the winding and the renderer culls back faces: a bare mesh whose floor faces
    down is flipped (with a warning) and gets the labels of the same mesh wound into the room."""
    right, wrong = tmp_path / "right" / "m.ply", tmp_path / "wrong" / "m.ply"
    right.parent.mkdir()
    wrong.parent.mkdir()
    write_box_room(right)
    mesh = read_mesh(right)
    write_ply(
        wrong,
        ply_fields(mesh.vertices),
        mesh.faces[:, ::-1].copy(),
    )
    res = run(right, "--out", tmp_path / "a", "--weights", weights)
    assert (
        res.exit_code == 0
        and "flipped" not in res.stderr
        and not (tmp_path / "a" / "m" / "m_upz_scale1_flipped.ply").exists()
    )
    res = run(wrong, "--out", tmp_path / "b", "--weights", weights)
    assert (
        res.exit_code == 0
        and f"{wrong}: its floor faces down (faces wound inside out): flipped" in res.stderr
    )
    flipped = read_mesh(tmp_path / "b" / "m" / "m_upz_scale1_flipped.ply")
    np.testing.assert_array_equal(flipped.faces, mesh.faces)
    labels = [read_labels(tmp_path / out / "predictions" / "m.txt", mesh.num_vertices) for out in "ab"]
    np.testing.assert_array_equal(labels[0], labels[1])
    written = read_mesh(tmp_path / "b" / "predictions" / "m_labels.ply")
    np.testing.assert_array_equal(written.faces, mesh.faces[:, ::-1])  # the output keeps the input's faces


def test_interrupted_run_resumes_with_continue(tmp_path, weights, scene_labels, monkeypatch):
    root = tmp_path / "data"
    for i in range(3):
        write_scannet_scene(root, f"scene100{i}_00", scene_labels, seed=i)
    (root / "scannetv2_val.txt").write_text("scene1000_00\nscene1001_00\nscene1002_00\n")
    out = tmp_path / "out"
    from jpseg.stages import predict as predict_stage

    real = predict_stage.run
    calls = []

    def interrupted(scene, *args, **kwargs):
        calls.append(scene.id)
        if scene.id == "scene1001_00":
            raise KeyboardInterrupt
        return real(scene, *args, **kwargs)

    monkeypatch.setattr(predict_stage, "run", interrupted)
    res = run("--data-root", root, "--split", "val", "--out", out, "--weights", weights)
    assert res.exit_code == 130
    preds = out / "predictions"
    assert sorted(p.name for p in preds.iterdir()) == [
        "scene1000_00.json",
        "scene1000_00.txt",
        "scene1000_00_labels.ply",
    ]
    first = (preds / "scene1000_00.txt").stat().st_mtime_ns
    monkeypatch.setattr(predict_stage, "run", real)
    res = run(
        "--data-root", root, "--split", "val", "--out", out, "--weights", weights, "--continue", "--json"
    )
    assert res.exit_code == 0, res.output
    assert [s.get("skipped", False) for s in json.loads(res.stdout)["scenes"]] == [True, False, False]
    assert (preds / "scene1000_00.txt").stat().st_mtime_ns == first
    for i in range(3):
        assert len(read_labels(preds / f"scene100{i}_00.txt")) == len(scene_labels)
    ev = CliRunner().invoke(
        cli, ["eval", "--split", "val", "--data-root", str(root), "--out", str(out), "--json"]
    )
    assert ev.exit_code == 0 and json.loads(ev.stdout)["scenes"] == 3


def test_shards_split_the_scenes(tmp_path, weights, scene_labels):
    root = tmp_path / "data"
    for i in range(3):
        write_scannet_scene(root, f"scene100{i}_00", scene_labels, seed=i)
    res = run(root / "scene100*", "--out", tmp_path / "out", "--weights", weights, "--shard", "1/2", "--json")
    assert res.exit_code == 0, res.output
    assert [s["scene_id"] for s in json.loads(res.stdout)["scenes"]] == ["scene1001_00"]
    assert run(root / "scene1000_00", "--weights", weights, "--shard", "2/2").exit_code == 2


def test_bad_weights_and_inputs_are_one_line_errors(tmp_path, weights):
    (tmp_path / "bad.safetensors").write_bytes(b"\x00" * 64)
    mesh = tmp_path / "m.ply"
    write_box_room(mesh)
    for args, message in [
        ((mesh, "--weights", tmp_path / "bad.safetensors"), "bad.safetensors"),
        ((tmp_path / "nothing.ply", "--weights", weights), "no such scene folder or mesh file"),
    ]:
        res = run(*args)
        assert res.exit_code == 1 and message in res.stderr and res.stderr.strip().count("\n") == 0


def test_an_id_that_is_no_plain_folder_name_is_a_one_line_usage_error(tmp_path, weights):
    """--id names a folder of the output root: nothing outside it, nothing of jpseg's own."""
    mesh = tmp_path / "m.ply"
    write_box_room(mesh)
    out = tmp_path / "out"
    for scene_id, message in [
        ("../escape", "is not a plain folder name"),
        ("", "is not a plain folder name"),
        (".", "is not a plain folder name"),
        ("a/b", "is not a plain folder name"),
        ("predictions", "is the name of jpseg's own predictions/ folder"),
    ]:
        res = run(mesh, "--weights", weights, "--out", out, "--id", scene_id)
        assert res.exit_code == 2 and res.stderr.count("\n") == 1, res.stderr  # one line (click's own: three)
        assert res.stderr.startswith(
            f"Error: Invalid value for '--id': scene id {scene_id!r} {message} (see "
        )
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["m.ply"]


def test_a_split_with_no_scenes_is_an_error_for_a_command_that_was_asked_for_it(tmp_path, weights):
    (tmp_path / "scannetv2_val.txt").write_text("")  # jpseg synth writes such a file for a small set
    res = run("--data-root", tmp_path, "--split", "val", "--weights", weights, "--out", tmp_path / "out")
    assert res.exit_code == 1 and res.stderr == f"error: {tmp_path}: the val split lists no scenes\n"


def test_up_and_scale_on_a_scene_folder_name_the_option_given(tmp_path, weights, scene_labels):
    folder = write_scannet_scene(tmp_path, "scene0000_00", scene_labels)
    for option, value in [("--scale", "0.5"), ("--up", "y")]:
        res = run(folder, "--weights", weights, "--out", tmp_path / "out", option, value)
        assert res.exit_code == 2 and res.stderr.count("\n") == 1
        assert res.stderr.startswith(
            f"Error: Invalid value for '{option}': --up and --scale convert bare meshes"
        )


@pytest.mark.parametrize("source", ["synthetic", "sfm"])
def test_image_branch_renders_backprojects_and_reuses_views(tmp_path, full_weights, source):
    from pathlib import Path

    points, image = full_weights
    scene = Path(__file__).parent.parent / "examples" / "scene1000_00"
    # the view settings come from the point weights (64x48, 3 views); SfM views differ from them
    args = [
        scene,
        "--out",
        tmp_path,
        "--weights",
        points,
        "--image-weights",
        image,
        "--source",
        source,
        "--json",
    ]
    if source == "sfm":
        args.append("--allow-mismatch")
    res = run(*args)
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)["scenes"][0]
    assert summary["uncovered_vertices"] == 0 and summary["inputs"]["image_features"]
    assert summary["stages"]["backproject"]["views"] == (
        3 if source == "synthetic" else summary["stages"]["render"]["views"]
    )
    n = summary["num_vertices"]
    feats = np.load(tmp_path / "scene1000_00" / "features" / source / "features.npy")
    assert feats.shape == (n, 256) and feats.dtype == np.float16
    assert len(read_labels(tmp_path / "predictions" / "scene1000_00.txt")) == n
    again = json.loads(run(*args).stdout)["scenes"][0]
    assert again["stages"]["render"]["skipped"] and again["stages"]["backproject"]["skipped"]


def test_colourless_mesh_through_the_image_branch_sees_grey_shading(tmp_path, full_weights):
    import cv2

    points, image = full_weights
    mesh = tmp_path / "grey.ply"
    n = write_box_room(mesh, colors=False)
    res = run(
        mesh,
        "--out",
        tmp_path / "out",
        "--weights",
        points,
        "--image-weights",
        image,
        "--view-size",
        "64x48",
        "--max-views",
        "3",
        "--json",
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)["scenes"][0]
    assert summary["uncovered_vertices"] == 0 and summary["inputs"]["image_features"]
    assert len(read_labels(tmp_path / "out" / "predictions" / "grey.txt", n)) == n
    # what the image network saw: headlight-shaded grey, no hue
    views = sorted((tmp_path / "out" / "grey" / "views" / "synthetic" / "color").glob("*.jpg"))
    assert len(views) == 3
    rgb = cv2.imread(str(views[0])).astype(int)
    hit = rgb.sum(axis=2) > 30
    assert hit.mean() > 0.5 and np.abs(rgb[hit] - rgb[hit].mean(axis=1, keepdims=True)).max() <= 6
    assert rgb[hit].std() > 2  # shaded, not flat


@pytest.mark.parametrize("suffix", [".glb", ".obj"])
def test_y_up_glb_and_obj_get_the_labels_of_the_z_up_ply(tmp_path, weights, suffix):
    """The example room written y-up as GLB (y-up by the glTF specification) and as OBJ (found by its
    floor), with no option: the labels of the z-up PLY of the same room, vertex for vertex."""
    import trimesh

    room = read_mesh(
        Path(__file__).resolve().parents[1] / "examples/scene1000_00/scene1000_00_vh_clean_2.ply"
    )
    y_up = np.stack([room.vertices[:, 0], room.vertices[:, 2], -room.vertices[:, 1]], 1)
    colours = np.concatenate([room.colors, np.full((room.num_vertices, 1), 255, np.uint8)], 1)
    trimesh.Trimesh(y_up, room.faces, vertex_colors=colours, process=False).export(tmp_path / f"room{suffix}")
    write_ply(
        tmp_path / "room.ply",
        ply_fields(room.vertices),
        room.faces,
    )
    for name, out, up in ((f"room{suffix}", "out-y", "y"), ("room.ply", "out-z", "z")):
        res = run(tmp_path / name, "--out", tmp_path / out, "--weights", weights)
        assert res.exit_code == 0, res.output
        assert f"up axis {up}: " in res.stderr
    labels = [
        read_labels(tmp_path / out / "predictions" / "room.txt", room.num_vertices)
        for out in ("out-y", "out-z")
    ]
    assert np.mean(labels[0] == labels[1]) >= 0.99


def test_a_point_cloud_is_labelled_by_the_bundled_geometry_network(tmp_path):
    """The example room's vertices as a point cloud (no faces) and no --weights: predict says it
    uses the geometry-only network, labels every point with the bundled points_geometry weights
    (normals estimated) and writes a labelled PLY of the points; weights that take image features,
    given for a point cloud, are refused in one line naming the geometry weights."""
    from jpseg.weights import BUNDLED_GEOMETRY

    geometry = bundled_weights(BUNDLED_GEOMETRY)
    room = read_mesh(EXAMPLE / "scene1000_00_vh_clean_2.ply")
    cloud = tmp_path / "cloud.ply"
    v, c = room.vertices, room.colors
    write_ply(cloud, ply_fields(v, c))
    res = run(cloud, "--out", tmp_path / "out")
    assert res.exit_code == 0, res.output
    assert "labelled by the geometry-only network" in res.stderr and "up axis z" in res.stderr
    summary = json.loads((tmp_path / "out" / "predictions" / "cloud.json").read_text())
    assert summary["weights"].endswith("points_geometry.safetensors") and summary["uncovered_vertices"] == 0
    assert summary["inputs"] == {"normals": True, "global_context": True, "image_features": False}
    labelled = read_mesh(tmp_path / "out" / "predictions" / "cloud_labels.ply")
    assert labelled.is_point_cloud and labelled.num_vertices == room.num_vertices
    labels = read_labels(tmp_path / "out" / "predictions" / "cloud.txt", room.num_vertices)
    assert np.array_equal(labelled.labels, labels) and len(np.unique(labels)) > 1
    blended = run(
        cloud, "--out", tmp_path / "out3", "--geometry-share", "0.5", "--geometry-weights", geometry
    )
    assert blended.exit_code == 0, blended.output  # (a point cloud: the geometry-only network alone)
    np.testing.assert_array_equal(read_labels(tmp_path / "out3" / "predictions" / "cloud.txt"), labels)
    res = run(cloud, "--out", tmp_path / "out2", "--weights", bundled_weights(BUNDLED_POINTS))
    assert (
        res.exit_code == 1 and "points_geometry.safetensors" in res.stderr and "Traceback" not in res.output
    )


def test_segment_vote_labels_whole_patches_and_the_weights_can_ask_for_it(tmp_path, weights):
    """--vote segments gives every patch of the mesh's over-segmentation one label, is recorded in
    the stamp (so --continue with the other vote predicts again) and is what weights recording
    training.inference.vote = segments get by default."""
    from jpseg.geometry import vertex_normals
    from jpseg.segments import over_segmentation
    from jpseg.weights import load_weights

    mesh = tmp_path / "m.ply"
    n = write_box_room(mesh)
    res = run(mesh, "--out", tmp_path / "out", "--weights", weights, "--vote", "segments", "--json")
    assert res.exit_code == 0, res.output
    summary = json.loads(res.stdout)["scenes"][0]
    assert summary["vote"] == "segments" and summary["stamp"]["settings"]["vote"] == "segments"
    room = read_mesh(mesh)
    patches = over_segmentation(room.vertices, room.faces, vertex_normals(room.vertices, room.faces))
    labels = read_labels(tmp_path / "out" / "predictions" / "m.txt", n)
    assert summary["segments"] == len(np.unique(patches))
    for p in np.unique(patches):
        assert len(np.unique(labels[patches == p])) == 1
    res = run(mesh, "--out", tmp_path / "out", "--weights", weights, "--continue", "--json")
    again = json.loads(res.stdout)["scenes"][0]
    assert not again.get("skipped") and again["vote"] == "vertex" and "vote" not in again["stamp"]["settings"]
    state, meta = load_weights(weights, "points")
    asking = tmp_path / "asking.safetensors"
    save_weights(asking, state, "points", meta["config"], {"inference": {"vote": "segments"}})
    res = run(mesh, "--out", tmp_path / "out3", "--weights", asking, "--json")
    assert json.loads(res.stdout)["scenes"][0]["vote"] == "segments"
    np.testing.assert_array_equal(read_labels(tmp_path / "out3" / "predictions" / "m.txt", n), labels)


def test_geometry_blend_averages_the_two_networks_and_the_weights_can_ask_for_it(
    tmp_path, weights, full_weights
):
    """--geometry-share S blends the geometry-only network's probabilities into the joint one's:
    the saved scores are (1 - S)·joint + S·geometry of the two networks run alone (every vertex is
    covered by both here); the stamp names the geometry weights and the share, so --continue with
    another share predicts again; joint weights that record ``inference.geometry`` (a file beside
    them) blend by default; a missing partner and a partner that takes image features are one-line
    errors."""
    import shutil

    from jpseg.weights import load_weights

    points, image = full_weights
    mesh = tmp_path / "m.ply"
    n = write_box_room(mesh)
    out, pred = tmp_path / "out", tmp_path / "out" / "predictions"
    base = [mesh, "--out", out, "--image-weights", image, "--save-scores", "--json"]

    def scores(*args):
        res = run(*base, *args)
        assert res.exit_code == 0, res.output
        return json.loads(res.stdout)["scenes"][0], np.load(pred / "m_scores.npy").astype(np.float64)

    _, joint = scores("--weights", points)
    _, shape = scores("--weights", weights)
    summary, mixed = scores("--weights", points, "--geometry-weights", weights, "--geometry-share", "0.25")
    np.testing.assert_allclose(mixed, 0.75 * joint + 0.25 * shape, atol=2e-3)
    assert summary["geometry_blend"] == {"weights": str(weights), "share": 0.25}
    assert (
        summary["stamp"]["settings"]["geometry_share"] == 0.25 and "geometry" in summary["stamp"]["weights"]
    )
    assert "geometry" in summary["timings"]
    again, _ = scores(
        "--weights", points, "--geometry-weights", weights, "--geometry-share", "0.5", "--continue"
    )
    assert not again.get("skipped")
    same, _ = scores(
        "--weights", points, "--geometry-weights", weights, "--geometry-share", "0.5", "--continue"
    )
    assert same.get("skipped")
    state, meta = load_weights(points, "points")
    folder = tmp_path / "ship"
    folder.mkdir()
    shutil.copyfile(weights, folder / "g.safetensors")
    asking = folder / "joint.safetensors"
    training = {**meta["training"], "inference": {"geometry": {"weights": "g.safetensors", "share": 0.25}}}
    save_weights(asking, state, "points", meta["config"], training)
    default, recorded = scores("--weights", asking)
    np.testing.assert_array_equal(recorded, mixed)
    assert default["geometry_blend"] == {"weights": str(folder / "g.safetensors"), "share": 0.25}
    off, alone = scores("--weights", asking, "--geometry-share", "0")
    assert "geometry_blend" not in off and "geometry_share" not in off["stamp"]["settings"]
    np.testing.assert_array_equal(alone, joint)
    (folder / "g.safetensors").unlink()
    res = run(*base, "--weights", asking)
    assert res.exit_code == 1 and "g.safetensors" in res.stderr and "Traceback" not in res.output
    res = run(*base, "--weights", points, "--geometry-weights", points, "--geometry-share", "0.5")
    assert res.exit_code == 2 and "takes image features" in res.output and "Traceback" not in res.output
    res = run(*base, "--weights", points, "--geometry-weights", weights)
    assert res.exit_code == 2 and "--geometry-share" in res.output and "Traceback" not in res.output
    for bad in (
        {"weights": "../g.safetensors", "share": 0.5},  # (not beside the weights)
        {"weights": "g.safetensors", "share": True},
        "g.safetensors",
    ):
        save_weights(asking, state, "points", meta["config"], {**training, "inference": {"geometry": bad}})
        res = run(*base, "--weights", asking)
        assert res.exit_code == 1 and "training.inference.geometry" in res.stderr, res.output
    save_weights(asking, state, "points", meta["config"], {**training, "inference": "segments"})
    res = run(*base, "--weights", asking)
    assert res.exit_code == 1 and "training.inference" in res.stderr and "Traceback" not in res.output
    shutil.copyfile(points, folder / "g.safetensors")  # a recorded partner that takes image features
    save_weights(asking, state, "points", meta["config"], training)
    res = run(*base, "--weights", asking)
    assert res.exit_code == 1 and "takes image features" in res.stderr and "joint.safetensors" in res.stderr
    assert len(read_labels(pred / "m.txt")) == n


def test_rotations_default_to_what_the_weights_record_and_are_stamped(tmp_path, weights):
    """--rotations N labels the scene N times turned (tests/test_predict.py checks the turns): point
    weights recording ``training.inference.rotations`` get it by default, the stamp records it when it
    is not 1 (so --continue with another count predicts again), and a recorded value that is not a
    whole number >= 1 is a one-line error naming the file."""
    from jpseg.weights import load_weights

    mesh = tmp_path / "m.ply"
    write_box_room(mesh)
    res = run(mesh, "--out", tmp_path / "out", "--weights", weights, "--json")
    plain = json.loads(res.stdout)["scenes"][0]
    assert plain["rotations"] == 1 and "rotations" not in plain["stamp"]["settings"]["windows"]
    state, meta = load_weights(weights, "points")
    asking = tmp_path / "asking.safetensors"
    save_weights(asking, state, "points", meta["config"], {"inference": {"rotations": 2}})
    res = run(mesh, "--out", tmp_path / "out", "--weights", asking, "--continue", "--json")
    turned = json.loads(res.stdout)["scenes"][0]
    assert not turned.get("skipped") and turned["rotations"] == 2
    assert turned["stamp"]["settings"]["windows"]["rotations"] == 2
    assert turned["network_inputs"] > plain["network_inputs"]  # a second pass over its own windows
    res = run(
        mesh, "--out", tmp_path / "out", "--weights", asking, "--rotations", "1", "--continue", "--json"
    )
    once = json.loads(res.stdout)["scenes"][0]
    assert once["rotations"] == 1 and not once.get("skipped")
    for bad in (0, "4", True):
        save_weights(asking, state, "points", meta["config"], {"inference": {"rotations": bad}})
        res = run(mesh, "--out", tmp_path / "bad", "--weights", asking)
        assert res.exit_code == 1 and "training.inference.rotations" in res.stderr
        assert "asking.safetensors" in res.stderr and "Traceback" not in res.output
