"""Stages never reuse work made from other inputs or settings (issue 11's scenarios, through the CLI).

Each scenario reruns ``jpseg predict`` into an output root that holds work from another input or
other settings and checks that the labels equal those of a clean run into a fresh root.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import write_box_room, write_scannet_scene

from jpseg import api
from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.io.benchmark import read_labels
from jpseg.io.mesh import ply_fields, read_mesh, write_ply
from jpseg.io.scannet import scene_from_path
from jpseg.stages.common import claim_scene
from jpseg.weights import load_weights, save_weights

EXAMPLE = Path(__file__).parent.parent / "examples" / "scene1000_00"


def predict(*args) -> tuple[int, str, dict | None]:
    """``jpseg predict --stride 1.0 ARGS --json``: (exit code, stderr, the one scene's summary)."""
    res = CliRunner().invoke(cli, ["predict", "--stride", "1.0", "--json", *[str(a) for a in args]])
    scenes = json.loads(res.stdout)["scenes"] if res.exit_code == 0 else [None]
    return res.exit_code, res.stderr, scenes[0]


def labels(root: Path, scene_id: str) -> np.ndarray:
    return read_labels(root / "predictions" / f"{scene_id}.txt")


@pytest.fixture
def image_args(full_weights):
    points, image = full_weights
    return ["--weights", points, "--image-weights", image]


def test_y_up_rerun_renders_again_and_matches_a_clean_run(tmp_path, image_args):
    mesh = tmp_path / "room.ply"
    write_box_room(mesh, up="y")
    code, err, _ = predict(mesh, "--out", tmp_path / "x", "--up", "z", *image_args)
    assert code == 0 and "pass --up y" in err
    code, err, again = predict(mesh, "--out", tmp_path / "x", "--up", "y", *image_args)
    assert code == 0 and not again["stages"]["render"]["skipped"]
    assert again["stages"]["render"]["redone"].startswith("were made from")
    assert again["stages"]["render"]["redone"].endswith("room_upy_scale1.ply")
    code, _, _ = predict(mesh, "--out", tmp_path / "clean", "--up", "y", *image_args)
    np.testing.assert_array_equal(labels(tmp_path / "x", "room"), labels(tmp_path / "clean", "room"))
    # --up auto (the default) finds the floor along y and reuses the --up y work
    code, _, auto = predict(mesh, "--out", tmp_path / "x", *image_args)
    assert code == 0 and auto["stages"]["render"]["skipped"]
    # the labelled PLY is in the input's own (y-up) frame
    np.testing.assert_array_equal(
        read_mesh(tmp_path / "x" / "predictions" / "room_labels.ply").vertices, read_mesh(mesh).vertices
    )


def test_scale_rerun_renders_again_and_matches_a_clean_run(tmp_path, image_args):
    mesh = tmp_path / "room.ply"
    room = tmp_path / "metres.ply"
    write_box_room(room)
    m = read_mesh(room)
    v = m.vertices * 2  # the room in half-metre units
    write_ply(mesh, ply_fields(v), m.faces)
    assert predict(mesh, "--out", tmp_path / "x", *image_args)[0] == 0
    code, err, again = predict(mesh, "--out", tmp_path / "x", "--scale", "0.5", *image_args)
    assert code == 0 and not again["stages"]["render"]["skipped"] and "redone" in again["stages"]["render"]
    assert predict(mesh, "--out", tmp_path / "clean", "--scale", "0.5", *image_args)[0] == 0
    np.testing.assert_array_equal(labels(tmp_path / "x", "room"), labels(tmp_path / "clean", "room"))
    out = read_mesh(tmp_path / "x" / "predictions" / "room_labels.ply")
    np.testing.assert_array_equal(out.vertices, v.astype(np.float32))  # in the input's units


def test_two_meshes_of_one_name_never_share_outputs(tmp_path, image_args):
    write_box_room(tmp_path / "room.ply")
    m = read_mesh(tmp_path / "room.ply")
    for name, v in (("c", m.vertices), ("d", m.vertices * np.float32([-1, -1, 1]))):  # d: rotated 180°
        (tmp_path / name).mkdir()
        write_ply(tmp_path / name / "mesh.ply", ply_fields(v), m.faces)
    out = tmp_path / "out"
    assert predict(tmp_path / "c" / "mesh.ply", "--out", out, *image_args)[0] == 0
    before = {p.name: p.read_bytes() for p in (out / "predictions").iterdir()}
    code, err, _ = predict(tmp_path / "d" / "mesh.ply", "--out", out, *image_args)
    assert code == 1 and "--id" in err and err.strip().count("\n") == 0
    assert {p.name: p.read_bytes() for p in (out / "predictions").iterdir()} == before
    code, _, d = predict(tmp_path / "d" / "mesh.ply", "--id", "mesh_d", "--out", out, *image_args)
    assert code == 0 and d["scene_id"] == "mesh_d"
    assert predict(tmp_path / "d" / "mesh.ply", "--out", tmp_path / "clean", *image_args)[0] == 0
    np.testing.assert_array_equal(labels(out, "mesh_d"), labels(tmp_path / "clean", "mesh"))
    assert (out / "predictions" / "mesh.txt").read_bytes() == before["mesh.txt"]


def test_a_scene_folder_whose_id_is_taken_is_not_told_to_use_id(tmp_path, scene_labels):
    """--id renames only bare meshes: the advice for two folders of one id is another --out."""
    a, b = (scene_from_path(write_scannet_scene(tmp_path / p, "scene0000_00", scene_labels)) for p in "ab")
    claim_scene(tmp_path / "out", a)
    with pytest.raises(InputError, match="belongs to .*: use another --out, or pass --force") as err:
        claim_scene(tmp_path / "out", b)
    assert "--id" not in str(err.value)


def test_view_settings_that_differ_from_the_weights_are_refused_or_rendered_again(tmp_path, image_args):
    out = tmp_path / "out"
    assert predict(EXAMPLE, "--out", out, *image_args)[0] == 0
    code, err, _ = predict(EXAMPLE, "--out", out, "--max-views", "2", "--view-size", "48x36", *image_args)
    assert code == 1 and "--max-views 2" in err and "--allow-mismatch" in err
    code, err, s = predict(
        EXAMPLE, "--out", out, "--max-views", "2", "--view-size", "48x36", "--allow-mismatch", *image_args
    )
    assert (
        code == 0
        and s["stages"]["render"]["views"] == 2
        and "max_views 3 -> 2" in s["stages"]["render"]["redone"]
    )
    assert "--allow-mismatch" in err  # the warning stays, even with --json
    views = json.loads((out / "scene1000_00" / "views" / "synthetic" / "views.json").read_text())
    assert (views["width"], views["height"]) == (48, 36) and not s["stages"]["backproject"]["skipped"]


def test_continue_redoes_a_scene_whose_mesh_changed(tmp_path):
    import shutil

    data, out = tmp_path / "data", tmp_path / "out"
    write_scannet_scene(data, "scene0000_00", np.ones(30, np.int64))
    xyz = _xyz_weights(tmp_path / "xyz.safetensors")
    assert predict(data / "scene0000_00", "--out", out, "--weights", xyz)[0] == 0
    assert predict(data / "scene0000_00", "--out", out, "--weights", xyz, "--continue")[2]["skipped"]
    shutil.rmtree(data / "scene0000_00")
    write_scannet_scene(data, "scene0000_00", np.ones(40, np.int64), seed=3)  # regenerated: 40 vertices
    res = CliRunner().invoke(
        cli,
        [
            "predict",
            str(data / "scene0000_00"),
            "--out",
            str(out),
            "--weights",
            str(xyz),
            "--continue",
            "--stride",
            "1.0",
        ],
    )
    assert (
        res.exit_code == 0
        and "finished prediction was made from" in res.stderr
        and "before it changed" in res.stderr
    )
    assert "predicting again" in res.stderr
    assert len(labels(out, "scene0000_00")) == 40


def _xyz_weights(path: Path) -> Path:
    import torch

    from jpseg.points.network import JointNet, preset
    from jpseg.train.points import PointsTrainConfig
    from jpseg.weights import save_weights

    torch.manual_seed(0)
    cfg = PointsTrainConfig(network=preset("lite", ablation="xyz", num_points=64, scene_points=128))
    save_weights(path, JointNet(cfg.network).state_dict(), "points", cfg.to_dict())
    return path


def test_other_image_weights_than_recorded_are_refused_and_old_outputs_stay_whole(tmp_path, full_weights):
    import shutil

    points, image = full_weights
    other = tmp_path / "other.safetensors"
    state, meta = load_weights(image, "image")
    save_weights(
        other,
        {k: v + 0.01 if v.is_floating_point() else v for k, v in state.items()},
        "image",
        meta["config"],
    )
    scene, out = tmp_path / "scene1000_00", tmp_path / "out"
    shutil.copytree(EXAMPLE, scene)
    assert predict(scene, "--out", out, "--weights", points, "--image-weights", image)[0] == 0
    before = {p.name: p.read_bytes() for p in (out / "predictions").iterdir()}
    code, err, _ = predict(scene, "--out", out, "--weights", points, "--image-weights", other)
    assert code == 1 and "--image-weights other.safetensors" in err and err.strip().count("\n") == 0
    assert {p.name: p.read_bytes() for p in (out / "predictions").iterdir()} == before
    # a rerun that fails on its input (a truncated mesh) leaves the previous outputs whole too
    ply = scene / "scene1000_00_vh_clean_2.ply"
    good = ply.read_bytes()
    ply.write_bytes(good[:5000])
    code, err, _ = predict(scene, "--out", out, "--weights", points, "--image-weights", image, "--force")
    assert code == 1 and "Traceback" not in err and err.strip().count("\n") == 0
    assert {p.name: p.read_bytes() for p in (out / "predictions").iterdir()} == before
    ply.write_bytes(good)
    code, _, s = predict(
        scene, "--out", out, "--weights", points, "--image-weights", other, "--allow-mismatch"
    )
    assert code == 0 and not s["stages"]["backproject"]["skipped"]


def test_api_predict_gives_the_cli_labels(tmp_path, image_args):
    points, image = image_args[1], image_args[3]
    from jpseg.points.settings import WindowSettings

    assert predict(EXAMPLE, "--out", tmp_path / "cli", *image_args)[0] == 0
    results = api.predict(
        EXAMPLE, out=tmp_path / "api", weights=points, image_weights=image, windows=WindowSettings(stride=1.0)
    )
    (summary,) = results.summaries
    assert summary["num_vertices"] == len(labels(tmp_path / "cli", "scene1000_00"))
    np.testing.assert_array_equal(
        labels(tmp_path / "cli", "scene1000_00"), labels(tmp_path / "api", "scene1000_00")
    )


def test_a_millimetre_mesh_is_refused_at_once_with_the_scale_hint(tmp_path):
    room = tmp_path / "room.ply"
    write_box_room(room)
    m = read_mesh(room)
    v = m.vertices * 1000
    write_ply(tmp_path / "mm.ply", ply_fields(v), m.faces)
    code, err, _ = predict(
        tmp_path / "mm.ply", "--out", tmp_path / "out", "--weights", _xyz_weights(tmp_path / "w")
    )
    assert code == 1 and "--scale 0.001" in err and "--max-windows" in err


@pytest.mark.parametrize(
    "command",
    ["predict", "render", "backproject", "eval", "train points", "train image", "synth", "colorize", "train"],
)
def test_help_loads_neither_torch_nor_open3d(command):
    code = (
        "import sys; from click.testing import CliRunner; from jpseg.cli.main import cli; "
        f"r = CliRunner().invoke(cli, {command.split()!r} + ['--help']); assert r.exit_code == 0, r.output; "
        "print(sorted(m for m in ('torch', 'open3d') if m in sys.modules))"
    )
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert res.stdout.strip() == "[]"


def test_continue_with_save_scores_writes_the_scores_and_id_renames_only_bare_meshes(tmp_path):
    folder = write_scannet_scene(tmp_path / "data", "scene0000_00", np.ones(30, np.int64))
    xyz, out = _xyz_weights(tmp_path / "xyz.safetensors"), tmp_path / "out"
    assert predict(folder, "--out", out, "--weights", xyz)[0] == 0
    code, _, s = predict(folder, "--out", out, "--weights", xyz, "--continue", "--save-scores")
    assert code == 0 and not s.get("skipped") and (out / "predictions" / "scene0000_00_scores.npy").is_file()
    confidence = read_mesh(out / "predictions" / "scene0000_00_labels.ply").confidence
    assert s["low_confidence_share"] == pytest.approx(float((confidence < 0.5).mean()), abs=1e-4)
    res = CliRunner().invoke(
        cli,
        [
            "colorize",
            str(out / "predictions" / "scene0000_00_labels.ply"),
            "--preview",
            str(tmp_path / "c.png"),
            "--confidence",
        ],
    )
    assert res.exit_code == 0 and (tmp_path / "c.png").is_file()
    res = CliRunner().invoke(cli, ["predict", str(folder), "--id", "other", "--weights", str(xyz)])
    assert res.exit_code == 2 and "--id names a bare mesh" in res.stderr
