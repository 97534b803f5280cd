"""`jpseg eval` and `jpseg colorize` end to end: results, files written, one-line errors, exit codes."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from click.testing import CliRunner
from helpers import write_scannet_scene

from jpseg.cli.main import cli
from jpseg.io.benchmark import write_labels
from jpseg.io.mesh import read_mesh, write_labelled_ply


def run(*args, env=None):
    return CliRunner().invoke(cli, [str(a) for a in args], env=env)


@pytest.fixture
def gt_pred(tmp_path, scene_labels):
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    for i in range(2):
        write_labels(gt / f"scene000{i}_00.txt", scene_labels)
    wrong = scene_labels.copy()
    wrong[:4] = 2  # 4 wall vertices predicted as floor
    write_labels(pred / "scene0000_00.txt", scene_labels)
    write_labels(pred / "scene0001_00.txt", wrong)
    return gt, pred


def test_eval_gt_folder_writes_reports(gt_pred):
    gt, pred = gt_pred
    res = run("eval", pred, "--gt", gt, "--json")
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    by_name = {c["name"]: c for c in data["classes"]}
    assert (by_name["wall"]["tp"], by_name["wall"]["fn"]) == (12, 4) and by_name["wall"]["iou"] == 12 / 16
    assert by_name["floor"]["iou"] == 16 / 20 and by_name["bed"]["iou"] == 1.0
    assert by_name["sofa"]["iou"] is None and "sofa" in data["absent_classes"]
    report = (pred.parent / "reports" / f"{pred.name}.txt").read_text()  # beside predictions/, not in it
    assert report.startswith("iou scores\nwall          (1 ): 0.750\n")
    assert (
        json.loads((pred.parent / "reports" / f"{pred.name}.json").read_text())["mean_iou"]
        == data["mean_iou"]
    )
    assert sorted(p.name for p in pred.iterdir()) == ["scene0000_00.txt", "scene0001_00.txt"]


def test_eval_warns_of_ids_outside_nyu40_and_scores_them_as_wrong(gt_pred, scene_labels):
    gt, pred = gt_pred
    odd = scene_labels.copy()
    odd[:3] = [77, 41, 77]  # three wall vertices given ids that are not nyu40 ids
    write_labels(pred / "scene0000_00.txt", odd)
    res = run("eval", pred, "--gt", gt, "--json", "--quiet")
    assert res.exit_code == 0, res.output
    warning = [line for line in res.stderr.splitlines() if "not nyu40 ids" in line]
    assert warning == [
        f"warning: {pred / 'scene0000_00.txt'}: 3 of 30 predictions are not nyu40 ids (0-40), "
        "e.g. 77; they count as wrong for their vertices' classes, as in the official script"
    ]
    data = json.loads(res.stdout)
    assert data["foreign_ids"] == [
        {"file": str(pred / "scene0000_00.txt"), "count": 3, "of": 30, "example": 77}
    ]
    wall = {c["name"]: c for c in data["classes"]}["wall"]
    assert (wall["tp"], wall["fn"], wall["fp"]) == (
        16 - 3 - 4,
        3 + 4,
        0,
    )  # 3 here, 4 as floor in the other scene


def test_eval_counts_negative_ids_in_labelled_plys_as_foreign(tmp_path, scene_labels):
    gt, pred = tmp_path / "gt", tmp_path / "pred"
    write_labels(gt / "scene0000_00.txt", scene_labels)
    odd = scene_labels.copy()
    odd[[2, 5]] = [-1, 41]  # a signed PLY label can be negative
    vertices = np.zeros((len(odd), 3), np.float32)
    write_labelled_ply(pred / "scene0000_00_labels.ply", vertices, None, odd)
    res = run("eval", pred, "--gt", gt, "--json", "--quiet")
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout)["foreign_ids"] == [
        {"file": str(pred / "scene0000_00_labels.ply"), "count": 2, "of": 30, "example": -1}
    ]


def test_eval_bare_split_uses_environment(tmp_path, scene_labels):
    root, out = tmp_path / "data", tmp_path / "out"
    write_scannet_scene(root, "scene1000_00", scene_labels)
    (root / "scannetv2_val.txt").write_text("scene1000_00\n")
    write_labels(out / "predictions" / "scene1000_00.txt", scene_labels)
    res = run("eval", "--split", "val", "--json", env={"JPSEG_DATA_ROOT": str(root), "JPSEG_OUT": str(out)})
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    present = [c for c in data["classes"] if c["iou"] is not None]
    assert len(present) == 5 and all(c["iou"] == 1.0 for c in present)  # ground truth vs itself


@pytest.mark.parametrize(
    "setup, message",
    [
        ("missing_gt", "has no ground-truth file"),
        ("count", "scene0000_00.txt: 31 labels but the ground truth"),
        ("nonint", "line 3 is not an integer"),
        ("nopred", "prediction folder does not exist"),
    ],
)
def test_eval_errors_are_one_line_exit_1(gt_pred, setup, message, scene_labels):
    gt, pred = gt_pred
    args = ["eval", pred, "--gt", gt]
    if setup == "missing_gt":
        write_labels(pred / "scene0009_00.txt", scene_labels)
    elif setup == "count":
        write_labels(pred / "scene0000_00.txt", np.append(scene_labels, 1))
    elif setup == "nonint":
        (pred / "scene0000_00.txt").write_text("1\n2\n3.0\n")
    elif setup == "nopred":
        args = ["eval", pred / "nothing", "--gt", gt]
    res = run(*args)
    assert res.exit_code == 1
    assert message in res.stderr and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr


@pytest.mark.parametrize("command", ["render", "backproject", "predict", "eval"])
def test_every_split_option_rejects_an_unknown_split_alike(gt_pred, command):
    res = run(command, "--data-root", gt_pred[0], "--split", "vall")
    assert res.exit_code == 2, res.output
    assert "'--split'" in res.stderr and "unknown split 'vall'" in res.stderr and res.stderr.count("\n") == 1


@pytest.mark.parametrize(
    "args, option",
    [
        (["predict", "x.ply", "--batch-size", "0"], "--batch-size"),
        (["predict", "x.ply", "--max-views", "0"], "--max-views"),
        (["predict", "x.ply", "--scale", "-1"], "--scale"),
        (["predict", "x.ply", "--stride", "0"], "--stride"),
        (["render", "x.ply", "--max-views", "0"], "--max-views"),
        (["render", "x.ply", "--view-size", "4x4"], "--view-size"),
        (["backproject", "x.ply", "--batch-size", "0"], "--batch-size"),
    ],
)
def test_bad_option_values_are_usage_errors_naming_the_option(args, option):
    res = run(*args)
    assert res.exit_code == 2, res.output
    assert f"'{option}'" in res.stderr and res.stderr.count("\n") == 1 and "Traceback" not in res.stderr


def test_eval_usage_error_is_exit_2(gt_pred):
    assert run("eval", gt_pred[1]).exit_code == 2


def test_colorize_labelled_ply_and_txt(tmp_path, scene_labels):
    folder = write_scannet_scene(tmp_path, "scene0000_00", scene_labels)
    mesh = folder / "scene0000_00_vh_clean_2.ply"
    write_labels(tmp_path / "p.txt", scene_labels)
    assert run("colorize", mesh, "--labels", tmp_path / "p.txt", "-o", tmp_path / "c.ply").exit_code == 0
    out = read_mesh(tmp_path / "c.ply")
    assert np.array_equal(out.labels, scene_labels) and out.colors[0].tolist() == [174, 199, 232]
    assert (
        run("colorize", folder / "scene0000_00_vh_clean_2.labels.ply", "-o", tmp_path / "d.ply").exit_code
        == 0
    )
    assert np.array_equal(read_mesh(tmp_path / "d.ply").labels, scene_labels)
    res = run("colorize", mesh, "-o", tmp_path / "e.ply")
    assert res.exit_code == 1 and "no 'label' vertex property" in res.stderr
    write_labels(tmp_path / "short.txt", scene_labels[:-1])
    res = run("colorize", mesh, "--labels", tmp_path / "short.txt", "-o", tmp_path / "e.ply")
    assert res.exit_code == 1 and "29 labels but the mesh has 30 vertices" in res.stderr
    assert not (tmp_path / "e.ply").exists()


def test_module_entry_point_and_legend():
    res = subprocess.run(
        [sys.executable, "-m", "jpseg", "colorize", "--legend"], capture_output=True, text=True
    )
    assert res.returncode == 0 and "shower curtain" in res.stdout and "158 218 229" in res.stdout


def test_bad_meshes_through_the_cli_are_one_line_exit_1(tmp_path):
    from helpers import write_bad_meshes

    for name, message in write_bad_meshes(tmp_path).items():
        res = run("colorize", tmp_path / name, "--labels", tmp_path / "x.txt", "-o", tmp_path / "o.ply")
        assert res.exit_code == 1, name
        assert message in res.stderr and name in res.stderr and res.stderr.count("\n") == 1
    assert not (tmp_path / "o.ply").exists()


def test_debug_shows_the_traceback(tmp_path):
    res = run("colorize", tmp_path / "missing.ply", "-o", tmp_path / "o.ply", "--debug")
    assert res.exit_code == 1 and res.exception is not None and "no such file" in str(res.exception)


def test_eval_output_file_named_json_keeps_both_reports(gt_pred, tmp_path):
    gt, pred = gt_pred
    res = run("eval", pred, "--gt", gt, "--output-file", tmp_path / "r.json", "--quiet")
    assert res.exit_code == 0, res.output
    assert (tmp_path / "r.json").read_text().startswith("iou scores\n")
    assert json.loads((tmp_path / "r.json.summary.json").read_text())["scenes"] == 2


def test_os_errors_are_one_line_exit_1(gt_pred, tmp_path):
    gt, pred = gt_pred
    (tmp_path / "blocker").write_text("a file where a folder is needed")
    res = run("eval", pred, "--gt", gt, "--output-file", tmp_path / "blocker" / "r.txt")
    assert res.exit_code == 1 and "blocker" in res.stderr and res.stderr.count("\n") == 1


def test_malformed_aggregation_is_an_input_error(tmp_path, scene_labels):
    from jpseg.errors import InputError
    from jpseg.io.scannet import scene_from_path

    folder = write_scannet_scene(tmp_path, "scene0000_00", scene_labels)
    (folder / "scene0000_00.aggregation.json").write_text(json.dumps({"segGroups": [{"segments": [0]}]}))
    with pytest.raises(InputError, match="malformed"):
        scene_from_path(folder).ground_truth()


def test_output_is_not_wrapped_or_cut_when_it_is_not_a_terminal(gt_pred):
    """Piped to a log, long paths and table rows stay whole, one per line (no 80-column wrapping)."""
    gt, pred = gt_pred
    deep = pred.parent / ("a_long_folder_name_" * 4) / "predictions"
    deep.parent.mkdir()
    pred.rename(deep)
    res = run("eval", deep, "--gt", gt)
    assert res.exit_code == 0, res.output
    report = deep.parent / "reports" / "predictions.txt"
    assert len(str(report)) > 100 and f"wrote {report} and predictions.json" in res.stderr.splitlines()
    rows = [line for line in res.stderr.splitlines() if line.startswith("│") and "shower curtain" in line]
    assert len(rows) == 1 and " 28 " in rows[0]


# ------------------------------------------------------------------ outputs never replace inputs


def _snapshot(*folders):
    return {p: p.read_bytes() for folder in folders for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.parametrize(
    "target, problem",
    [
        ("pred/scene0000_00.txt", "is inside the predictions folder"),  # would replace a prediction
        ("pred/report.txt", "is inside the predictions folder"),  # the next eval would read it
        ("pred", "is inside the predictions folder"),
        ("gt/scene0001_00.txt", "would replace the input file"),
        ("gt_link.txt", "would replace the input file"),  # a hard link to a ground-truth file
    ],
)
def test_eval_refuses_an_output_file_in_pred_or_over_an_input(gt_pred, tmp_path, target, problem):
    gt, pred = gt_pred
    os.link(gt / "scene0000_00.txt", tmp_path / "gt_link.txt")
    before = _snapshot(gt, pred)
    res = run("eval", pred, "--gt", gt, "--output-file", tmp_path / target)
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith("Error: Invalid value for '--output-file': ") and problem in res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert _snapshot(gt, pred) == before and not (tmp_path / "reports").exists()
    assert run("eval", pred, "--gt", gt, "--quiet").exit_code == 0  # and the next eval still works


def test_eval_refuses_an_output_file_whose_json_twin_replaces_a_scene_file(tmp_path, scene_labels):
    root, pred = tmp_path / "data", tmp_path / "pred"
    folder = write_scannet_scene(root, "scene1000_00", scene_labels)
    (root / "scannetv2_val.txt").write_text("scene1000_00\n")
    write_labels(pred / "scene1000_00.txt", scene_labels)
    before = _snapshot(root)
    res = run(
        "eval",
        pred,
        "--split",
        "val",
        "--data-root",
        root,
        "--output-file",
        folder / "scene1000_00.aggregation.txt",
    )
    assert res.exit_code == 2, res.output
    assert "'--output-file'" in res.stderr and res.stderr.count("\n") == 1
    assert f"would replace the input file {folder / 'scene1000_00.aggregation.json'}" in res.stderr
    assert _snapshot(root) == before
    mesh = folder / "scene1000_00_vh_clean_2.ply"
    res = run("eval", pred, "--split", "val", "--data-root", root, "--output-file", mesh)
    assert res.exit_code == 2 and f"{mesh} would replace the input file" in res.stderr
    assert _snapshot(root) == before


# ------------------------------------------------------------- which side of a mismatch is wrong


def test_eval_count_mismatch_names_the_prediction_and_the_ground_truth(gt_pred, scene_labels):
    gt, pred = gt_pred
    write_labels(gt / "scene0001_00.txt", scene_labels[:5])  # the ground truth is the short one
    res = run("eval", pred, "--gt", gt)
    assert res.exit_code == 1
    assert res.stderr == (
        f"error: {pred / 'scene0001_00.txt'}: 30 labels but the ground truth {gt / 'scene0001_00.txt'} has "
        "5\n"
    )
    (pred / "scene0001_00.txt").unlink()
    write_labelled_ply(pred / "scene0001_00_labels.ply", np.zeros((30, 3), np.float32), None, scene_labels)
    res = run("eval", pred, "--gt", gt)
    assert res.exit_code == 1 and res.stderr == (
        f"error: {pred / 'scene0001_00_labels.ply'}: 30 labelled vertices but the ground truth "
        f"{gt / 'scene0001_00.txt'} has 5\n"
    )


@pytest.fixture
def split_scene(tmp_path):
    """A val scene whose last 10 vertices are unlabelled (so segs.json can be cut short) and its
    prediction."""
    labels = np.array([1] * 10 + [2] * 10 + [0] * 10)
    root, pred = tmp_path / "data", tmp_path / "pred"
    folder = write_scannet_scene(root, "scene1000_00", labels)
    (root / "scannetv2_val.txt").write_text("scene1000_00\n")
    write_labels(pred / "scene1000_00.txt", labels)
    return root, folder, pred


def test_eval_names_a_scene_ground_truth_that_disagrees_with_its_mesh(split_scene):
    root, folder, pred = split_scene
    mesh = folder / "scene1000_00_vh_clean_2.ply"
    segs = folder / "scene1000_00_vh_clean_2.0.010000.segs.json"
    data = json.loads(segs.read_text())
    data["segIndices"] = data["segIndices"][:20]
    segs.write_text(json.dumps(data))
    res = run("eval", pred, "--split", "val", "--data-root", root)
    assert res.exit_code == 1
    assert res.stderr == f"error: {segs}: 20 segment indices but the mesh {mesh} has 30 vertices\n"
    segs.unlink()  # now the ground truth comes from labels.ply
    labelled = folder / "scene1000_00_vh_clean_2.labels.ply"
    write_labelled_ply(labelled, np.zeros((12, 3), np.float32), None, np.ones(12, np.int64))
    res = run("eval", pred, "--split", "val", "--data-root", root)
    assert res.exit_code == 1
    assert res.stderr == f"error: {labelled}: 12 labelled vertices but the mesh {mesh} has 30 vertices\n"


def test_eval_names_a_short_prediction_against_a_scene(split_scene):
    root, folder, pred = split_scene
    write_labels(pred / "scene1000_00.txt", np.ones(7, np.int64))
    res = run("eval", pred, "--split", "val", "--data-root", root)
    segs = folder / "scene1000_00_vh_clean_2.0.010000.segs.json"
    assert res.exit_code == 1
    assert res.stderr == f"error: {pred / 'scene1000_00.txt'}: 7 labels but the ground truth {segs} has 30\n"


@pytest.mark.parametrize(
    "setup, culprit, message",
    [
        ("gt_is_a_file", "gt", "is a file, not a folder (--gt takes a folder of <scene>.txt files)"),
        (
            "pred_is_a_file",
            "pred",
            "is a file, not a folder (PRED is a folder of <scene>.txt or <scene>_labels.ply)",
        ),
        ("no_gt", "gt", "ground-truth folder does not exist"),
    ],
)
def test_eval_says_what_is_wrong_with_the_pred_and_gt_paths(gt_pred, setup, culprit, message):
    gt, pred = gt_pred
    paths = {"gt": gt, "pred": pred}
    if setup == "gt_is_a_file":
        paths["gt"] = gt / "scene0000_00.txt"
    elif setup == "pred_is_a_file":
        paths["pred"] = pred / "scene0000_00.txt"
    else:
        paths["gt"] = gt.parent / "nonexist"
    res = run("eval", paths["pred"], "--gt", paths["gt"])
    assert res.exit_code == 1
    assert res.stderr == f"error: {paths[culprit]}: {message}\n"


def test_eval_warns_of_ground_truth_ids_outside_nyu40_and_scores_as_before(gt_pred, scene_labels):
    gt, pred = gt_pred
    ignored = scene_labels.copy()
    ignored[[0, 16]] = 0  # a wall and a cabinet vertex without a class: not counted
    write_labels(gt / "scene0000_00.txt", ignored)
    res_ignored = run("eval", pred, "--gt", gt, "--json", "--quiet")
    odd = scene_labels.copy()
    odd[[0, 16]] = [41, -3]  # the same vertices with ids that are not nyu40 ids: not counted either
    write_labels(gt / "scene0000_00.txt", odd)
    res = run("eval", pred, "--gt", gt, "--json", "--quiet")
    assert res.exit_code == 0 and res_ignored.exit_code == 0, res.output
    warning = [line for line in res.stderr.splitlines() if "not nyu40 ids" in line]
    assert warning == [
        f"warning: {gt / 'scene0000_00.txt'}: 2 of 30 ground-truth labels are not nyu40 ids (0-40), "
        "e.g. 41; their vertices are not counted, as in the official script"
    ]
    assert "not nyu40 ids" not in res_ignored.stderr
    data, reference = json.loads(res.stdout), json.loads(res_ignored.stdout)
    assert data["foreign_gt_ids"] == [
        {"file": str(gt / "scene0000_00.txt"), "count": 2, "of": 30, "example": 41}
    ]
    assert data["foreign_ids"] == [] and reference["foreign_gt_ids"] == []
    assert data["classes"] == reference["classes"] and data["mean_iou"] == reference["mean_iou"]
    wall = {c["name"]: c for c in data["classes"]}["wall"]
    assert (wall["tp"], wall["fn"]) == (7 + 4, 4)  # 7 of 8 counted here, 4 of 8 right in the other scene


# ------------------------------------------------------------------------------------- colorize


@pytest.fixture
def mesh_and_labels(tmp_path, scene_labels):
    folder = write_scannet_scene(tmp_path, "scene0000_00", scene_labels)
    mesh = folder / "scene0000_00_vh_clean_2.ply"
    write_labels(folder / "l.txt", scene_labels)
    return folder, mesh, folder / "l.txt"


@pytest.mark.parametrize(
    "args, option, problem",
    [
        (["-o", "l.txt"], "--output", "l.txt is the --labels file"),
        (["--preview", "scene0000_00_vh_clean_2.ply"], "--preview", "is the input mesh"),
        (["-o", "scene0000_00_vh_clean_2.ply"], "--output", "is the input mesh"),
        (["-o", "./sub/../l.txt"], "--output", "is the --labels file"),  # the same file once resolved
        (["-o", "hard.txt"], "--output", "hard.txt is the --labels file"),  # a hard link
        (["-o", "c.ply", "--preview", "c.ply"], "--preview", "c.ply is also the --output file"),
    ],
)
def test_colorize_refuses_an_output_that_is_an_input(mesh_and_labels, args, option, problem):
    folder, mesh, labels = mesh_and_labels
    (folder / "sub").mkdir()
    os.link(labels, folder / "hard.txt")
    before = _snapshot(folder)
    args = [folder / a if i % 2 else a for i, a in enumerate(args)]
    res = run("colorize", mesh, "--labels", labels, *args)
    assert res.exit_code == 2, res.output
    assert res.stderr.startswith(f"Error: Invalid value for '{option}': ") and problem in res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert _snapshot(folder) == before and not (folder / "c.ply").exists()


@pytest.mark.parametrize("bad", [41, -1, 1000])
def test_colorize_refuses_labels_that_are_not_nyu40_ids(mesh_and_labels, scene_labels, bad):
    folder, mesh, _ = mesh_and_labels
    odd = scene_labels.copy()
    odd[[6, 9]] = [bad, 77]
    write_labels(folder / "odd.txt", odd)
    res = run("colorize", mesh, "--labels", folder / "odd.txt", "-o", folder / "c.ply")
    assert res.exit_code == 1
    assert res.stderr == f"error: {folder / 'odd.txt'}: line 7 holds {bad}, not a nyu40 id (0-40)\n"
    assert not (folder / "c.ply").exists()


def test_colorize_refuses_a_labelled_ply_with_labels_that_are_not_nyu40_ids(tmp_path, scene_labels):
    odd = scene_labels.copy()
    odd[4] = 41
    write_labelled_ply(tmp_path / "odd_labels.ply", np.zeros((30, 3), np.float32), None, odd)
    res = run("colorize", tmp_path / "odd_labels.ply", "-o", tmp_path / "c.ply")
    assert res.exit_code == 1
    assert (
        res.stderr == f"error: {tmp_path / 'odd_labels.ply'}: vertex 4 has label 41, not a nyu40 id (0-40)\n"
    )
    assert not (tmp_path / "c.ply").exists()


def test_colorize_legend_with_a_mesh_but_no_output_says_what_is_missing(mesh_and_labels):
    folder, mesh, labels = mesh_and_labels
    res = run("colorize", mesh, "--legend")
    assert res.exit_code == 2 and res.stdout == ""  # no table printed before the error
    assert (
        "Error: --legend prints the palette on its own (jpseg colorize --legend); with a MESH also give "
        "-o/--output OUT.ply and/or --preview OUT.png" in res.stderr
    )
    res = run("colorize", "--legend", "-o", folder / "c.ply")
    assert res.exit_code == 2 and res.stdout == "" and "need a MESH" in res.stderr
    res = run("colorize", mesh, "--labels", labels, "--legend", "-o", folder / "c.ply")
    assert res.exit_code == 0 and "shower curtain" in res.stdout and (folder / "c.ply").is_file()


def test_running_out_of_memory_is_one_line_and_exit_1(tmp_path, monkeypatch):
    import jpseg.stages.colorize as colorize_stage

    def exhausted(*_args, **_kw):
        raise MemoryError("Unable to allocate 224. GiB for an array with shape (16, 25000, 25000, 6)")

    monkeypatch.setattr(colorize_stage, "load_labelled", exhausted)
    res = run("colorize", tmp_path / "m.ply", "-o", tmp_path / "o.ply")
    assert res.exit_code == 1 and res.stderr.count("\n") == 1
    assert (
        res.stderr.startswith("error: out of memory (Unable to allocate 224. GiB") and "smaller" in res.stderr
    )


def test_sigterm_unwinds_like_ctrl_c_leaving_no_temporary_file(tmp_path, monkeypatch):
    """A SIGTERM (main() installs the handler) mid-write exits 143 with one line, and the atomic
    write's temporary file goes with it, as on Ctrl-C."""
    import os
    import signal

    import jpseg.stages.colorize as colorize_stage
    from jpseg.cli import main as main_module
    from jpseg.io.atomic import atomic_path

    def killed_mid_write(_mesh, out):
        with atomic_path(out) as tmp:
            tmp.write_bytes(b"half a file")
            os.kill(os.getpid(), signal.SIGTERM)

    mesh = tmp_path / "in" / "m.ply"
    write_labelled_ply(mesh, np.eye(3, dtype=np.float32), np.array([[0, 1, 2]]), np.array([1, 2, 3]))
    monkeypatch.setattr(colorize_stage, "colorize", killed_mid_write)
    previous = signal.signal(signal.SIGTERM, main_module._terminate)
    try:
        res = run("colorize", mesh, "-o", tmp_path / "out" / "o.ply")
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert res.exit_code == 143 and res.stderr == "terminated; finished outputs are kept, rerun to resume\n"
    assert list((tmp_path / "out").iterdir()) == []


def test_ctrl_c_that_a_library_turned_into_another_error_is_still_an_interrupt(tmp_path, monkeypatch):
    """open3d's import, hit by Ctrl-C, raises ImportError from the KeyboardInterrupt: exit 130."""
    import jpseg.stages.colorize as colorize_stage

    def interrupted_import(*_args, **_kw):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise ImportError("initialization failed") from None

    monkeypatch.setattr(colorize_stage, "load_labelled", interrupted_import)
    res = run("colorize", tmp_path / "m.ply", "-o", tmp_path / "o.ply")
    assert res.exit_code == 130 and res.stderr == "interrupted; finished outputs are kept, rerun to resume\n"
