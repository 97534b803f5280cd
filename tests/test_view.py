"""`jpseg view` without a browser: the colours of every layer, as viser holds them to send, against
the files they come from; hiding, highlighting, decimation, picking; the command's errors, its
Ctrl-C, and that no other command imports viser. (test_view_browser.py looks at it in Chromium.)"""

from __future__ import annotations

import json
import os
import signal
import socket
import struct
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import labelled_room, write_scannet_scene
from plyfile import PlyData
from scipy.spatial import cKDTree

from jpseg import api
from jpseg.classes import NYU40_NAMES, PALETTE, VALID_CLASS_IDS
from jpseg.cli.main import cli
from jpseg.io.benchmark import write_prediction
from jpseg.io.layout import PredictionFiles, predictions_2d_dir
from jpseg.io.mesh import ply_fields, write_labelled_ply, write_ply

SCENE = "scene0707_00"
# three.js's ACES filmic tone mapping, as viser's client applies it to mesh materials (GLSL's
# column-major matrices written out as rows), and the sRGB encoding after it
ACES_IN = np.array([[0.59719, 0.35458, 0.04823], [0.07600, 0.90834, 0.01566], [0.02840, 0.13383, 0.83777]])
ACES_OUT = np.array(
    [[1.60475, -0.53108, -0.07367], [-0.10208, 1.10813, -0.00605], [-0.00327, -0.07276, 1.07602]]
)


def on_screen(linear: np.ndarray) -> np.ndarray:
    """The sRGB colours (float, 0..255) that three.js draws for unlit linear vertex colours."""
    v = (linear / 0.6) @ ACES_IN.T
    fitted = (v * (v + 0.0245786) - 0.000090537) / (v * (0.983729 * v + 0.4329510) + 0.238081)
    c = np.clip(fitted @ ACES_OUT.T, 0.0, 1.0)
    return 255 * np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def read_glb(data: bytes) -> dict[str, np.ndarray]:
    """POSITION, COLOR_0 and the triangles of a one-mesh GLB."""
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    binary = data[20 + length + 8 :]
    primitive = doc["meshes"][0]["primitives"][0]
    out = {}
    kinds = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}
    widths = {"VEC3": 3, "SCALAR": 1}
    for name, index in [*primitive["attributes"].items(), ("indices", primitive["indices"])]:
        accessor = doc["accessors"][index]
        view = doc["bufferViews"][accessor["bufferView"]]
        dtype = kinds[accessor["componentType"]]
        count = accessor["count"] * widths[accessor["type"]]
        out[name] = np.frombuffer(binary, dtype, count, view["byteOffset"]).reshape(accessor["count"], -1)
    out["faces"] = out.pop("indices").reshape(-1, 3)
    return out


def drawn_colors(viewer) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, on-screen colours rounded to uint8) of the mesh viser holds for the scene."""
    glb = read_glb(viewer.node.glb_data)
    return glb["POSITION"], glb["faces"], np.round(on_screen(glb["COLOR_0"].astype(np.float64))).astype(int)


def ply_vertex(path: Path) -> np.ndarray:
    return PlyData.read(str(path))["vertex"].data


@pytest.fixture(scope="module")
def predicted(tmp_path_factory, geometry_weights):
    """A small room in ScanNet's layout (segs + aggregation ground truth with unannotated and
    ceiling vertices, random colours), predicted by ``jpseg predict``, with 2D-only labels written as
    ``backproject --labels`` writes them. Returns (output root, scene folder, ground truth, 2D)."""
    base = tmp_path_factory.mktemp("view")
    vertices, faces, truth = labelled_room(step=0.25)
    truth[vertices[:, 2] > 2.3] = 22  # the tops of the walls: ceiling (no benchmark class)
    truth[(vertices[:, 0] < 0.5) & (vertices[:, 2] < 0.05)] = 0  # a corner of the floor unannotated
    folder = write_scannet_scene(base / "data", SCENE, truth, mesh=(vertices, faces))
    root = base / "out"
    api.predict(str(folder), out=root, weights=geometry_weights, stride=1.0)
    two_d = np.roll(truth, 7).clip(1, 40)
    write_prediction(PredictionFiles.of(predictions_2d_dir(root), SCENE), vertices, faces, two_d)
    return root, folder, truth, two_d


@pytest.fixture
def viewer(predicted):
    shown = api.view(str(predicted[0]))
    shown.shading.value = False
    yield shown
    shown.stop()


def test_every_layer_shows_the_colours_of_its_file(predicted, viewer):
    root, folder, truth, two_d = predicted
    labelled = ply_vertex(root / "predictions" / f"{SCENE}_labels.ply")
    labels, confidence = labelled["label"], labelled["confidence"]
    scan = ply_vertex(folder / f"{SCENE}_vh_clean_2.ply")
    import cv2

    viridis = cv2.applyColorMap(np.round(confidence * 255).astype(np.uint8)[:, None], cv2.COLORMAP_VIRIDIS)
    benchmark = np.isin(truth, VALID_CLASS_IDS)
    errors = np.where(benchmark, np.where(labels == truth, 0, 1), 2)
    expected = {
        "scan colours": np.stack([scan["red"], scan["green"], scan["blue"]], 1),
        "labels": PALETTE[labels],
        "confidence": viridis[:, 0, ::-1],
        "2D-only labels": PALETTE[two_d],
        "ground truth": PALETTE[truth],
        "errors": np.array([(44, 160, 44), (214, 39, 40), (190, 190, 190)])[errors],
    }
    assert list(viewer.layer.options) == list(expected)
    assert 0 < np.mean(errors == 1) < 1 and np.mean(errors == 2) > 0  # (all three kinds present)
    for layer, colours in expected.items():
        viewer.layer.value = layer
        vertices, faces, shown = drawn_colors(viewer)
        assert len(vertices) == len(labels) and len(faces) == viewer.scene.mesh.faces.shape[0]
        assert np.abs(shown - colours.astype(int)).max() <= 1, layer
    assert "mIoU" in viewer.title.content and "<td>ceiling</td>" in viewer.key.content


def test_shading_darkens_each_vertex_as_the_previews_light_it(viewer):
    flat = drawn_colors(viewer)[2]
    viewer.shading.value = True
    lit = drawn_colors(viewer)[2]
    shade = lit.sum(axis=1) / np.maximum(flat.sum(axis=1), 1)
    assert np.abs(lit - flat * shade[:, None]).max() <= 2.5  # one factor per vertex, all channels
    normals = viewer.drawn.normals
    floor = normals[:, 2] > 0.99
    view = viewer.light
    expected = 0.35 + 0.65 * np.abs(normals @ view)  # the previews' headlight along the view
    assert np.abs(shade - expected)[flat.sum(axis=1) > 150].max() < 0.02
    assert shade[floor].std() < 0.01 and abs(shade[floor].mean() - shade[~floor].mean()) > 0.05


def test_hidden_classes_are_left_out_and_a_highlighted_one_stands_out(viewer):
    labels = viewer.scene.mesh.labels
    present = np.unique(labels)
    hidden, highlighted = int(present[0]), int(present[-1])
    viewer.class_boxes[hidden].value = False
    _, faces, _ = drawn_colors(viewer)
    assert len(faces) and not np.isin(faces, np.flatnonzero(labels == hidden)).any()
    viewer.class_boxes[hidden].value = True
    viewer.highlight.value = NYU40_NAMES[highlighted]
    _, faces, colours = drawn_colors(viewer)
    own = labels == highlighted
    assert own.any() and np.abs(colours[own] - PALETTE[highlighted]).max() <= 1
    faded = PALETTE[labels[~own]] * 0.2 + 255 * 0.8
    assert np.abs(colours[~own] - faded).max() <= 1.5 and len(faces) == len(viewer.scene.mesh.faces)


def test_a_click_names_the_vertex_its_prediction_confidence_and_ground_truth(predicted, viewer):
    truth = predicted[2]
    mesh = viewer.scene.mesh
    floor = np.flatnonzero((np.abs(mesh.vertices[:, 2]) < 0.01) & (mesh.vertices[:, 0] > 1.0))
    target = floor[len(floor) // 2]
    viewer.click(mesh.vertices[target] + [0.0, 0.0, 5.0], (0.0, 0.0, -1.0))
    text = viewer.picked.content
    predicted_name = NYU40_NAMES[mesh.labels[target]]
    assert f"vertex {target:,}" in text
    assert f"predicted: **{predicted_name}**, confidence {mesh.confidence[target]:.2f}" in text
    verdict = "right" if mesh.labels[target] == truth[target] else "wrong"
    assert f"ground truth: **{NYU40_NAMES[truth[target]]}** ({verdict})" in text
    assert f"2D-only: {NYU40_NAMES[predicted[3][target]]}" in text
    viewer.click((50.0, 50.0, 50.0), (0.0, 0.0, 1.0))
    assert viewer.picked.content.startswith("Nothing there")


def test_a_large_mesh_is_decimated_for_viewing_and_says_so(predicted):
    root = predicted[0]
    viewer = api.view(str(root), max_faces=400)
    try:
        viewer.shading.value = False
        vertices, faces, colours = drawn_colors(viewer)
        mesh = viewer.scene.mesh
        assert len(faces) <= 400 < len(mesh.faces) and "decimated for viewing" in viewer.title.content
        _, nearest = cKDTree(mesh.vertices).query(vertices)
        assert np.abs(colours - PALETTE[mesh.labels[nearest]]).max() <= 1
    finally:
        viewer.stop()


def test_a_point_cloud_is_drawn_as_points_in_its_labels(tmp_path):
    vertices, _, labels = labelled_room(step=0.3)
    write_labelled_ply(tmp_path / "cloud_labels.ply", vertices, None, labels)
    viewer = api.view(str(tmp_path / "cloud_labels.ply"))
    try:
        assert np.array_equal(viewer.node.colors, PALETTE[labels])
        assert np.allclose(viewer.node.points, vertices, atol=1e-2)  # (sent as float16)
        assert viewer.layer.options == ("labels",)
    finally:
        viewer.stop()


def test_an_output_root_offers_each_of_its_scenes(predicted, tmp_path):
    root = tmp_path / "two"
    vertices, faces, labels = labelled_room(step=0.5)
    for sid, shift in (("a", 0), ("b", 3)):
        write_prediction(
            PredictionFiles.of(root / "predictions", sid), vertices, faces, np.roll(labels, shift)
        )
    viewer = api.view(str(root))
    try:
        viewer.shading.value = False
        assert viewer.scene_choice.options == ("a", "b") and viewer.scene.id == "a"
        viewer.scene_choice.value = "b"
        assert viewer.scene.id == "b" and "**b**" in viewer.title.content
        assert np.abs(drawn_colors(viewer)[2] - PALETTE[np.roll(labels, 3)]).max() <= 1
    finally:
        viewer.stop()


def test_a_scene_folder_is_viewed_with_its_prediction_under_out(predicted, tmp_path):
    root, folder, truth, _ = predicted
    viewer = api.view(str(folder), out=root)
    try:
        assert viewer.scene.id == SCENE and np.array_equal(viewer.scene.ground_truth, truth)
        assert viewer.layer.options[-2:] == ("ground truth", "errors")
    finally:
        viewer.stop()


def test_a_layer_whose_file_does_not_fit_is_left_out_with_a_note(predicted, tmp_path):
    import shutil

    root = tmp_path / "out"
    shutil.copytree(predicted[0] / "predictions", root / "predictions")
    vertices, faces, labels = labelled_room(step=0.5)  # (another mesh)
    write_prediction(PredictionFiles.of(predictions_2d_dir(root), SCENE), vertices, faces, labels)
    viewer = api.view(str(root))
    try:
        assert "2D-only labels" not in viewer.layer.options and "ground truth" in viewer.layer.options
        (note,) = viewer.scene.notes
        assert note.startswith("no 2D-only labels") and f"has {len(vertices)} vertices" in note
        assert "no 2D-only labels" in viewer.title.content
    finally:
        viewer.stop()


def run_view(*args):
    return CliRunner().invoke(cli, ["view", *[str(a) for a in args]])


@pytest.mark.parametrize(
    "case, message",
    [
        ("missing", "no such file or folder"),
        ("unlabelled", "PLY has no 'label' vertex property"),
        ("unpredicted", "no prediction for scene scene0707_00"),
        ("empty", "neither a scene folder"),
        ("not_ply", "not a PLY"),
    ],
)
def test_bad_input_is_one_line_and_exit_1(tmp_path, predicted, case, message):
    _, folder, _, _ = predicted
    vertices, faces, _ = labelled_room(step=0.5)
    write_ply(tmp_path / "bare.ply", ply_fields(vertices), faces)
    (tmp_path / "empty").mkdir()
    (tmp_path / "notes.txt").write_text("1\n")
    given = {
        "missing": [tmp_path / "nothing.ply"],
        "unlabelled": [tmp_path / "bare.ply"],
        "unpredicted": [folder, "--out", tmp_path / "elsewhere"],
        "empty": [tmp_path / "empty"],
        "not_ply": [tmp_path / "notes.txt"],
    }[case]
    res = run_view(*given)
    assert res.exit_code == 1, res.output
    assert message in res.output and len(res.output.strip().splitlines()) == 1


def test_a_port_in_use_is_one_line_and_exit_1(predicted):
    ply = predicted[0] / "predictions" / f"{SCENE}_labels.ply"
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = run_view(ply, "--port", port)
    assert res.exit_code == 1 and f"port {port} on 127.0.0.1 is in use" in res.output
    assert len(res.output.strip().splitlines()) == 1


def test_the_view_serves_until_ctrl_c_and_stops_with_exit_130(predicted):
    ply = predicted[0] / "predictions" / f"{SCENE}_labels.ply"
    proc = subprocess.Popen(
        [sys.executable, "-m", "jpseg", "view", str(ply), "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        # (a suite started in the background, as `cmd &` starts it, ignores SIGINT, and so would the
        # viewer: Python installs no Ctrl-C handler where SIGINT is ignored)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        lines = []
        while not lines or lines[-1] != "}\n":
            lines.append(proc.stdout.readline())
            assert lines[-1], proc.stderr.read()
        started = json.loads("".join(lines))
        assert started["url"].startswith("http://127.0.0.1:") and started["scenes"] == [SCENE]
        page = urllib.request.urlopen(started["url"], timeout=30).read()
        assert b"<html" in page.lower()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(60) == 130
        err = proc.stderr.read()
        assert "viewer stopped" in err and "Traceback" not in err and "viser" not in err
    finally:
        proc.kill()
        proc.wait()


def test_without_viser_the_command_says_how_to_install_it(predicted):
    ply = predicted[0] / "predictions" / f"{SCENE}_labels.ply"
    code = (
        "import sys; sys.modules['viser'] = None; sys.argv = ['jpseg', 'view', sys.argv[1]]; "
        "from jpseg.cli.main import main; main()"
    )
    res = subprocess.run([sys.executable, "-c", code, str(ply)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 1 and "pip install 'jpseg[view]'" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and res.stdout == ""


def test_no_other_command_imports_the_viewer(predicted):
    """`jpseg --help`, `jpseg view --help` and the other commands import neither viser nor its
    dependencies, nor the viewer's modules."""
    pred = predicted[0] / "predictions"
    code = f"""
import sys
from click.testing import CliRunner
from jpseg.cli.main import cli
evaluate = ["eval", {str(pred)!r}, "--gt", {str(pred)!r}, "-q"]
for args in (["--help"], ["view", "--help"], ["colorize", "--legend"], evaluate, ["predict", "--help"]):
    res = CliRunner().invoke(cli, args)
    assert res.exit_code in (0, 1), (args, res.output)
viewer = ("viser", "websockets", "msgspec", "zstandard")
heavy = [m for m in sys.modules if m.split(".")[0] in viewer or m.startswith("jpseg.view")]
print(heavy)
"""
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"
