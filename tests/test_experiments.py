"""experiments/: the Table 3 ablation switches, the table definitions, and one row end to end on a
tiny corpus (second run skips it)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from jpseg.evaluate import class_scores
from jpseg.points.config import ABLATIONS, preset
from jpseg.points.network import JointNet

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "experiments"))

import report  # noqa: E402
import tables  # noqa: E402
import texture_gain  # noqa: E402

SWITCHES = {  # the paper's Table 3 rows: (normals, scene encoder / gc, image features / d)
    "xyz": (False, False, False),
    "xyz+gc": (False, True, False),
    "normal": (True, False, False),
    "global": (True, True, False),
    "xyz+n+d": (True, False, True),
    "full": (True, True, True),
}


@pytest.mark.parametrize("name", ["lite", "paper"])
def test_every_table3_row_has_its_switches(name):
    assert set(ABLATIONS) == set(SWITCHES)
    for ablation, (normals, scene, images) in SWITCHES.items():
        cfg = preset(name, ablation)
        assert (cfg.use_normals, cfg.use_scene, cfg.use_image_features) == (normals, scene, images)
        assert cfg.in_channels == 3 * normals + 256 * images
        assert cfg.local_levels == preset(name).local_levels  # only the switches change


@pytest.mark.parametrize("ablation", list(SWITCHES))
def test_every_ablation_builds_and_runs_forward(ablation):
    cfg = preset("lite", ablation, num_points=256, scene_points=512, image_feature_dim=4)
    torch.manual_seed(0)
    net = JointNet(cfg).eval()
    g = torch.Generator().manual_seed(0)
    xyz, sxyz = torch.rand(1, 256, 3, generator=g) * 1.5, torch.rand(1, 512, 3, generator=g) * 4
    feats = torch.randn(1, 256, cfg.in_channels, generator=g)
    sfeats = torch.randn(1, 512, cfg.in_channels, generator=g)
    with torch.no_grad():
        logits = net(xyz, feats, sxyz, sfeats)
    assert logits.shape == (1, 256, 20) and torch.isfinite(logits).all()


def test_tables_name_every_row_and_use_known_ablations():
    keys = [(r.table, r.key) for rows in tables.TABLES.values() for r in rows]
    assert len(keys) == len(set(keys)) == 4 + 6 + 4 + 8
    for rows in tables.TABLES.values():
        for r in rows:
            assert r.ablation is None or r.ablation in ABLATIONS
            assert r.paper_classes is None or len(r.paper_classes) == 20
    t3 = {r.name: r.paper for r in tables.TABLE3}
    assert t3 == {
        "xyz": 53.5,
        "xyz + gc": 57.1,
        "xyz + n": 60.0,
        "xyz + n + gc": 62.2,
        "xyz + n + d": 66.3,
        "xyz + n + d + gc": 68.2,
    }
    for r in (*tables.TABLE1, *tables.TABLE3):  # the per-class rows average to the paper's mIoU ...
        mean = sum(r.paper_classes) / 20
        # ... but the full SfM row's, printed twice, averages 68.7 against the 68.2 the paper states
        assert mean == pytest.approx(68.695 if r.paper_classes == tables.FULL_SFM else r.paper, abs=0.08)


def test_report_shows_rows_not_run(tmp_path):
    out = tmp_path / "RESULTS.md"
    report.write(tmp_path / "results", out)
    text = out.read_text()
    rows = sum(len(rows) for rows in tables.TABLES.values())
    # every ordering, every row of the tables and every row's per-class line
    assert text.count("| not run |") == len(tables.ORDERINGS) + 2 * rows and "xyz + n + d + gc" in text


def _report_with(tmp_path: Path, name: str, content: dict) -> str:
    """RESULTS.md as report.py writes it from one JSON at ``results/cpu/<name>``."""
    path = tmp_path / "results" / "cpu" / name
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps(content))
    report.write(tmp_path / "results", tmp_path / "RESULTS.md")
    return (tmp_path / "RESULTS.md").read_text()


def test_report_lists_the_largest_confusions(tmp_path):
    confusion = np.zeros((41, 41), int)
    confusion[5, 5], confusion[5, 6], confusion[11, 1] = 30, 10, 4  # chair 10 as sofa; picture 4 as wall
    row = {
        "commit": "0" * 40,
        "generator_version": 5,
        "corpus": {"train": 1, "val": 1, "test": 1, "seed": 0},
        "absent_from_test": ["bed"],
        "seeds": [0],
        "miou": 0.5,
        "miou_min": 0.5,
        "miou_max": 0.5,
        "classes": {"chair": 0.75, "bed": 0.0},
        "confusion": confusion.tolist(),
    }
    text = _report_with(tmp_path, "table1/deeplab.json", row)
    assert "| DeepLab | picture → wall 100.0 % | chair → sofa 25.0 % |  |  |  |" in text
    # bed, predicted but absent from the test rooms, is no score of the row
    assert "| DeepLab | measured | – | – | 75.0 | " + " | ".join(["–"] * 17) + " |" in text


def test_one_row_end_to_end_then_skipped(tmp_path):
    """Table 4's 1.5 m row on 4 coarse rooms: synth, train points (2 steps), predict, eval."""
    cmd = [
        sys.executable,
        str(REPO / "experiments" / "paper.py"),
        "table4",
        "--budget",
        "cpu",
        "--dry-run",
        "--rows",
        "stride-1.5",
        "--work",
        str(tmp_path),
    ]
    env_path = {"PYTHONPATH": str(REPO)}
    committed = REPO / "experiments" / "results" / "cpu" / "table4" / "stride-1.5.json"
    before = committed.read_bytes() if committed.exists() else None
    first = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env={**_env(), **env_path})
    assert first.returncode == 0, first.stdout + first.stderr
    result = json.loads((tmp_path / "results" / "cpu" / "table4" / "stride-1.5.json").read_text())
    for key in (
        "commands",
        "generator_version",
        "seeds",
        "per_seed",
        "miou",
        "miou_min",
        "miou_max",
        "miou_test_classes",
        "absent_from_test",
        "classes",
        "seconds",
        "corpus",
        "paper",
        "settings",
    ):
        assert key in result, key
    assert result["settings"]["stride"] == 1.5 and result["settings"]["ablation"] == "global"
    assert result["corpus"]["test"] == 1 and result["seeds"] == [0]
    assert 0 <= result["miou"] <= 1 and set(result["classes"]) == set(tables.PAPER_CLASSES)
    confusion = np.array(result["confusion"])  # the seed's own, whose IoUs the row reports
    assert confusion.shape == (41, 41) and "confusion" not in result["per_seed"][0]
    for cls in class_scores(confusion):
        assert result["classes"][cls.name] == (cls.iou if cls.tp + cls.fp + cls.fn else None), cls.name
    assert any(
        c["command"].startswith("jpseg predict") and "--stride 1.5" in c["command"]
        for c in result["commands"]
    )
    assert (
        committed.read_bytes() if committed.exists() else None
    ) == before  # a dry run writes under --work only
    assert "| 1.5 m | 59.5 |" in (tmp_path / "RESULTS.md").read_text()
    second = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env={**_env(), **env_path})
    assert second.returncode == 0 and "skipped" in second.stdout, second.stdout + second.stderr
    # a row whose result is gone runs its steps again, each as its stage decides: the finished
    # training is kept, and predict --continue keeps the finished prediction of the same model
    row_json = tmp_path / "results" / "cpu" / "table4" / "stride-1.5.json"
    (prediction,) = (tmp_path / "out" / "geometry" / "predictions").glob("*.txt")
    written = prediction.stat().st_mtime_ns
    row_json.unlink()
    rerun = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env={**_env(), **env_path})
    assert rerun.returncode == 0 and "started" in rerun.stdout, rerun.stdout + rerun.stderr
    redone = json.loads(row_json.read_text())
    assert redone["per_seed"] == result["per_seed"] and prediction.stat().st_mtime_ns == written
    assert all(c.get("reused") for c in redone["commands"] if c["command"].startswith("jpseg train points"))
    third = subprocess.run(
        [*cmd, "--seeds", "2"], capture_output=True, text=True, cwd=REPO, env={**_env(), **env_path}
    )
    assert third.returncode == 0 and "holds seeds [0], 2 asked, rerun" in third.stdout, (
        third.stdout + third.stderr
    )
    again = json.loads((tmp_path / "results" / "cpu" / "table4" / "stride-1.5.json").read_text())
    assert again["seeds"] == [0, 1] and again["per_seed"][0] == result["per_seed"][0]  # seed 0 reused
    assert (
        sum(c["command"].startswith("jpseg train points") and not c.get("reused") for c in again["commands"])
        == 1
    )
    # a recorded row that does not read is run again (from the same steps: the same scores)
    row_json.write_text('{"seeds": [0, 1], "per_seed"')
    fifth = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, env={**_env(), **env_path})
    assert fifth.returncode == 0 and "does not read as a row result" in fifth.stdout, (
        fifth.stdout + fifth.stderr
    )
    assert json.loads(row_json.read_text())["per_seed"] == [again["per_seed"][0]]


def test_a_recorded_row_is_skipped_and_one_with_fewer_seeds_runs_the_others(tmp_path, monkeypatch, capsys):
    """paper.py's own decision, the stages' aside: a row whose result stands is skipped; one with
    fewer seeds than asked runs with the seeds it holds; one that does not read, or was made with
    other budget settings, runs afresh."""
    import paper

    ran = []

    def row(self, row, seeds, before=None):
        ran.append((seeds, before is not None))
        settings = {**paper.row_settings(row, self.budget), "max_views": None}
        made = {
            "seeds": seeds,
            "generator_version": paper.GENERATOR_VERSION,
            "settings": settings,
            "budget_settings": paper.budget_settings(self.budget),
            "miou": 0.5,
            "seconds": 1.0,
        }
        paper.write_text(paper.result_path(self.results, row), json.dumps(made))
        return made

    monkeypatch.setattr(paper.Runner, "row", row)
    monkeypatch.setattr(report, "write", lambda *_: None)
    argv = ["table4", "--budget", "cpu", "--dry-run", "--rows", "stride-1.5", "--work", str(tmp_path)]
    result = tmp_path / "results" / "cpu" / "table4" / "stride-1.5.json"
    assert paper.main(argv) == 0 and ran == [([0], False)]
    assert paper.main(argv) == 0 and ran == [([0], False)] and "skipped" in capsys.readouterr().out
    assert paper.main([*argv, "--seeds", "2"]) == 0 and ran[-1] == ([0, 1], True)
    result.write_text('{"seeds": [0, 1], "per_seed"')
    assert paper.main(argv) == 0 and ran[-1] == ([0], False)
    assert "does not read as a row result" in capsys.readouterr().out
    made = json.loads(result.read_text())
    result.write_text(json.dumps({**made, "budget_settings": {**made["budget_settings"], "seeds": 9}}))
    assert paper.main(argv) == 0 and ran[-1] == ([0], False)
    assert "was made with other budget settings, rerun" in capsys.readouterr().out


def _env() -> dict[str, str]:
    import os

    return dict(os.environ)


def test_table5_takes_shares_of_the_greedy_views(tmp_path, monkeypatch):
    """With a cap, a share of it; without, a share of the mean count the full greedy render picked."""
    import budgets
    import paper

    data = tmp_path / "data"
    data.mkdir()
    for split, scenes in (("train", ["a", "b"]), ("val", ["c"]), ("test", ["d"])):
        (data / f"scannetv2_{split}.txt").write_text("\n".join(scenes))
    for scene, picked in zip("abcd", (30, 50, 40, 40), strict=True):
        meta = tmp_path / "out" / "synthetic-all" / scene / "views" / "synthetic" / "views.json"
        meta.parent.mkdir(parents=True)
        meta.write_text(json.dumps({"selected": picked, "coverage": 0.9}))
    rendered = []  # (the full view set is there already: its render commands keep it)
    full = paper.Runner(budgets.BUDGETS["full"], tmp_path, tmp_path / "results", 1)
    monkeypatch.setattr(full, "run", lambda args, capture=False: rendered.append(args[3:]) or "")
    assert [full.view_count(s) for s in (0.1, 0.3, 0.5, 1.0)] == [4, 12, 20, None]
    assert all(a[0] == "render" and a[a.index("--view-size") + 1] == "640x480" for a in rendered)
    cpu = paper.Runner(budgets.BUDGETS["cpu"], tmp_path, tmp_path / "results", 1)
    assert [cpu.view_count(s) for s in (0.1, 0.3, 0.5, 1.0)] == [4, 12, 20, 40]


def test_rows_compare_over_the_classes_the_test_rooms_hold():
    import paper

    classes = [
        {"name": "wall", "iou": 0.5, "tp": 5, "fn": 3},
        {"name": "floor", "iou": 0.9, "tp": 9, "fn": 1},
        {"name": "bed", "iou": 0.0, "tp": 0, "fn": 0},  # absent from test, predicted: 0 by the benchmark
        {"name": "sink", "iou": None, "tp": 0, "fn": 0},
    ]  # absent and not predicted: NaN
    confusion = {"ids": list(range(41)), "rows_gt_cols_pred": [[0] * 41] * 41}
    got = paper.seed_scores(
        1, {"mean_iou": (0.5 + 0.9 + 0.0) / 3, "classes": classes, "confusion_matrix": confusion}
    )
    assert got["miou_test_classes"] == pytest.approx(0.7) and got["miou"] == pytest.approx(1.4 / 3)
    assert got["absent_from_test"] == ["bed", "sink"] and got["classes"]["bed"] == 0.0 and got["seed"] == 1


def test_orderings_name_rows_the_paper_puts_in_that_order():
    rows = {(r.table, r.key): r for table in tables.TABLES.values() for r in table}
    for o in tables.ORDERINGS:
        assert rows[(o.table, o.lower)].paper < rows[(o.table, o.higher)].paper, o


def test_verdict_compares_the_seed_ranges():
    def row(low, high, seeds=(0, 1)):
        return {
            "miou_test_classes": (low + high) / 2,
            "miou_test_classes_min": low,
            "miou_test_classes_max": high,
            "miou": 0.0,
            "miou_min": 0.0,
            "miou_max": 0.0,
            "seeds": list(seeds),
        }

    assert report.verdict(row(0.20, 0.26), row(0.27, 0.30)) == "holds"
    assert report.verdict(row(0.2, 0.2, [0]), row(0.3, 0.3, [0])) == "holds (one run each: no spread)"
    assert (
        report.verdict(row(0.2, 0.2, [0]), row(0.25, 0.3)) == "holds"
    )  # the other row's seeds give a spread
    assert report.verdict(row(0.20, 0.26), row(0.25, 0.40)) == "within the spread"  # ranges overlap
    assert report.verdict(row(0.20, 0.26), row(0.18, 0.19)) == "reversed"
    assert report.verdict(row(0.2, 0.2), None) == "not run"
    lines = report.orderings_md(
        {("table1", "deeplab"): row(0.18, 0.18, [0]), ("table1", "ours-sfm"): row(0.3, 0.32)},
        tables.ORDERINGS[1:2],
    )
    assert lines[-2] == (
        "| 1 | joint (SfM poses) beats the 2D network alone | 55.5 < 68.2 | 18.0 (18.0–18.0) vs 31.0 "
        "(30.0–32.0) | holds | – |"
    )


def test_rows_of_the_same_models_compare_seed_by_seed():
    """Table 4's strides share one model per seed: seed 0 gains 2 points, seed 1 loses 1, although
    the seed ranges (model variance) overlap either way."""

    def row(*per_seed):
        return {"per_seed": [{"seed": s, "miou_test_classes": v} for s, v in enumerate(per_seed)]}

    wide, narrow = (next(r for r in tables.TABLE4 if r.key == k) for k in ("stride-1.5", "stride-1.05"))
    assert report.paired(wide, narrow, [row(0.40, 0.50), row(0.42, 0.51)]) == "+2.0, +1.0 (holds)"
    assert report.paired(wide, narrow, [row(0.40, 0.50), row(0.42, 0.49)]) == "+2.0, -1.0 (mixed)"
    assert report.paired(wide, narrow, [row(0.40, 0.50), None]) == "–"
    xyz, gc = (next(r for r in tables.TABLE3 if r.key == k) for k in ("xyz", "xyz+gc"))  # models of their own
    assert report.paired(xyz, gc, [row(0.40, 0.50), row(0.42, 0.51)]) == "–"


def test_row_json_keeps_each_list_of_numbers_on_one_line():
    import paper

    row = {
        "confusion": [[1, 0], [2, 3]],
        "seeds": [0, 1],
        "small": 2.5e-05,
        "command": "jpseg x [\n 1 ]",
        "none": [],
    }
    text = paper.dumps(row)
    assert json.loads(text) == row
    assert "  [1, 0],\n  [2, 3]\n" in text and '"seeds": [0, 1]' in text and text.endswith("}\n")


def _six_vertex_test_room(tmp_path: Path, view_sets: tuple, predictions: list) -> dict[str, list[Path]]:
    """A one-room test split under ``tmp_path/data`` (six vertices: wall, wall, floor, floor, chair,
    chair), each view set's ``counts.npy`` (``(source, max views, counts)``) and each row's seed-0
    predictions (``(row, labels)``) as paper.py leaves them; returns the rows' prediction folders."""
    from paper import scores_folder, view_set

    from jpseg.io.benchmark import write_labels
    from jpseg.io.layout import features_dir
    from jpseg.io.mesh import write_labelled_ply

    scene, data = "scene0000_00", tmp_path / "data"
    (data / "scans" / scene).mkdir(parents=True)
    (data / "scannetv2_test.txt").write_text(scene + "\n")
    vertices, faces = np.eye(6, 3, dtype=np.float32) + np.arange(6)[:, None], np.array([[0, 1, 2], [3, 4, 5]])
    for suffix in ("_vh_clean_2.ply", "_vh_clean_2.labels.ply"):
        write_labelled_ply(
            data / "scans" / scene / f"{scene}{suffix}", vertices, faces, np.array([1, 1, 2, 2, 5, 5])
        )
    for source, count, seen in view_sets:
        folder = features_dir(tmp_path / "out" / view_set(source, count), scene, source)
        folder.mkdir(parents=True)
        np.save(folder / "counts.npy", np.array(seen, np.int32))
    folders = {}
    for row, labels in predictions:
        folder = scores_folder(tmp_path, row) / "seed0" / "predictions"
        folder.mkdir(parents=True, exist_ok=True)
        write_labels(folder / f"{scene}.txt", labels)
        folders[row.key] = [folder]
    return folders


def test_coverage_scores_each_group_of_vertices(tmp_path):
    """Six vertices: SfM views see 0, 2, 4; synthetic views 0, 1, 4, 5; every row is right
    everywhere but vertex 5 (a chair called wall), which only the synthetic views saw."""
    import view_coverage

    sets = (("sfm", None, [1, 0, 3, 0, 1, 0]), ("synthetic", 7, [2, 1, 0, 0, 2, 1]))
    rows = [
        (row, [1, 1, 2, 2, 5, 5] if row.key == "ours-syn" else [1, 1, 2, 2, 5, 1]) for row in tables.TABLE1
    ]
    folders = _six_vertex_test_room(tmp_path, sets, rows)
    got = view_coverage.measure(tmp_path, folders, 7)
    assert {g: v["vertices"] for g, v in got["groups"].items()} == {
        "both": 2,
        "synthetic only": 2,
        "SfM only": 1,
        "neither": 1,
    }
    assert got["groups"]["both"]["views_per_vertex"] == {"sfm": 1.0, "synthetic": 2.0}
    assert got["groups"]["SfM only"]["views_per_vertex"] == {"sfm": 3.0, "synthetic": 0.0}
    # synthetic only: wall 1 of 2 (1 right, 1 chair called wall), chair 0 → (0.5 + 0) / 2
    wrong = {"both": [1.0], "synthetic only": [0.25], "SfM only": [1.0], "neither": [1.0]}
    right = {g: [1.0] for g in wrong}
    assert got["rows"] == {row.key: right if row.key == "ours-syn" else wrong for row in tables.TABLE1}
    text = _report_with(tmp_path, "investigations/coverage.json", got)
    assert "| synthetic only | 33.3 % | 0.0, 1.0 | 25.0 | 25.0 | 25.0 | 100.0 | holds |" in text
    assert "| both | 33.3 % | 1.0, 2.0 | 100.0 | 100.0 | 100.0 | 100.0 | within the spread |" in text
    assert "**Out of date**" in text  # (measured from none of the rows' recorded runs)


def test_an_investigation_is_out_of_date_once_its_rows_are_run_again(tmp_path):
    cpu = tmp_path / "results" / "cpu"
    (cpu / "table1").mkdir(parents=True)
    row = {
        "commit": "0" * 40,
        "generator_version": 5,
        "corpus": {"train": 1, "val": 1, "test": 1, "seed": 0},
        "absent_from_test": [],
        "seeds": [0, 1],
        "miou": 0.55,
        "miou_min": 0.5,
        "miou_max": 0.6,
        "classes": {},
        "confusion": np.zeros((41, 41), int).tolist(),
        "per_seed": [{"seed": 0, "miou": 0.5}, {"seed": 1, "miou": 0.6}],
    }
    found = {
        "scenes": 1,
        "groups": {"both": {"share": 1.0, "views_per_vertex": {"sfm": 1, "synthetic": 1}}},
        "rows": {"ours-syn": {"both": [0.5, 0.6]}},
        "measured_from": report.measured_runs({"table1/ours-syn": row}),
    }
    (cpu / "investigations").mkdir()
    (cpu / "investigations" / "coverage.json").write_text(json.dumps(found))
    texts = []
    for miou in (0.6, 0.7):  # the row as measured, then its seed 1 scored again
        row["per_seed"][1]["miou"] = miou
        (cpu / "table1" / "ours-syn.json").write_text(json.dumps(row))
        report.write(tmp_path / "results", tmp_path / "RESULTS.md")
        texts.append((tmp_path / "RESULTS.md").read_text())
    assert "| both | 100.0 % | 1.0, 1.0 | 55.0 (50.0–60.0) | not run |" in texts[0]
    assert "**Out of date**" not in texts[0] and "**Out of date**" in texts[1]


def test_image_help_groups_vertices_by_the_2d_networks_verdict(tmp_path):
    """Wall, wall, floor, floor, chair, chair; the SfM views miss vertex 5; the 2D network calls
    vertex 1 floor. Geometry alone calls both chairs wall; the image rows follow the 2D network
    where it saw and call vertex 5 wall too."""
    import image_help

    deeplab, geometry, joint = [1, 2, 2, 2, 5, 5], [1, 1, 2, 2, 1, 1], [1, 2, 2, 2, 5, 1]
    rows = [
        (image_help.DEEPLAB, deeplab),
        *((row, joint if "+d" in row.key else geometry) for row in image_help.ROWS),
    ]
    folders = _six_vertex_test_room(tmp_path, (("sfm", None, [1, 1, 1, 1, 1, 0]),), rows)
    (labels_2d,) = folders.pop("deeplab")
    got = image_help.measure(tmp_path, folders, labels_2d)
    assert {g: v["vertices"] for g, v in got["groups"].items()} == {
        "the 2D network right": 4,
        "the 2D network wrong": 1,
        "no view": 1,
    }
    # right (vertices 0, 2, 3, 4): geometry has wall 1/2, floor 2/2, chair 0/1 → (0.5 + 1 + 0) / 3
    assert got["rows"]["xyz+n+gc"] == {
        "the 2D network right": [0.5],
        "the 2D network wrong": [1.0],
        "no view": [0.0],
    }
    assert got["rows"]["xyz+n+d+gc"] == {
        "the 2D network right": [1.0],
        "the 2D network wrong": [0.0],
        "no view": [0.0],
    }
    text = _report_with(tmp_path, "investigations/image.json", got)
    assert "| the 2D network right | 66.7 % | 50.0 | 50.0 | 100.0 | 100.0 | holds |" in text
    assert "| the 2D network wrong | 16.7 % | 100.0 | 100.0 | 0.0 | 0.0 | reversed |" in text


def test_view_shares_group_vertices_by_the_smallest_set_that_saw_them(tmp_path):
    """Four nested view sets (1, 2, 3, 5 views) see vertex 0 first at 10 %, 1 at 30 %, 2 and 3 at
    50 %, 4 at 100 %, and 5 never; Ours 10 % calls floor vertex 2 wall, every other row is right."""
    import view_shares

    counts = {1: [1, 0, 0, 0, 0, 0], 2: [2, 1, 0, 0, 0, 0], 3: [2, 1, 1, 1, 0, 0], 5: [3, 1, 2, 1, 1, 0]}
    right = [1, 1, 2, 2, 5, 5]
    labels = [(row, [1, 1, 1, 2, 5, 5] if row.key == "joint-10" else right) for row in tables.TABLE5]
    folders = _six_vertex_test_room(tmp_path, tuple(("synthetic", n, c) for n, c in counts.items()), labels)
    shares = dict(zip(["10 %", "30 %", "50 %", "100 %"], counts, strict=True))
    got = view_shares.measure(tmp_path, folders, shares)
    assert {g: v["vertices"] for g, v in got["groups"].items()} == {
        "first seen at 10 %": 1,
        "first seen at 30 %": 1,
        "first seen at 50 %": 2,
        "first seen at 100 %": 1,
        "seen by none": 1,
    }
    assert got["groups"]["first seen at 50 %"]["views_per_vertex"] == {
        "10 %": 0,
        "30 %": 0,
        "50 %": 1,
        "100 %": 1.5,
    }
    # floor vertices 2, 3: one right, one called wall (a class the group does not hold) → IoU 1 / 2
    assert got["rows"]["joint-10"]["first seen at 50 %"] == [0.5]
    assert got["rows"]["joint-100"] == {g: [1.0] for g in got["groups"]}
    text = _report_with(tmp_path, "investigations/shares.json", got)
    assert "| first seen at 50 % | 33.3 % | 0.0 / 0.0 / 1.0 / 1.5 | 100.0 | 50.0 |" in text
    assert (
        "| 100.0 | 50.0 | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 | 100.0 | 10 %: holds; 50 %: within the "
        "spread |" in text
    )
    assert text.count("10 %: within the spread; 50 %: within the spread |") == 4
    assert "10 %: 1, 30 %: 2, 50 %: 3, 100 %: 5" in text


def test_an_investigation_refuses_a_foreign_work_folder_and_missing_rows(tmp_path, capsys):
    import budgets
    import groups
    import paper

    with pytest.raises(SystemExit):
        groups.investigation_args("doc", ["--work", str(tmp_path)])
    assert "not a paper.py work folder" in capsys.readouterr().err
    paper.claim_work(tmp_path, budgets.BUDGETS["full"])
    with pytest.raises(SystemExit):
        groups.investigation_args("doc", ["--work", str(tmp_path), "--budget", "cpu"])
    assert "made with other budget settings" in capsys.readouterr().err
    assert groups.investigation_args("doc", ["--work", str(tmp_path), "--budget", "full"])[0] == tmp_path
    with pytest.raises(SystemExit, match="no result yet for table5/deeplab-10, table5/joint-10"):
        groups.recorded_rows(tmp_path, tmp_path / "results", tables.TABLE5[:2])
    for row in tables.TABLE5[:2]:  # recorded, but their predictions are not in this work folder
        (tmp_path / "results" / "table5").mkdir(parents=True, exist_ok=True)
        (tmp_path / "results" / "table5" / f"{row.key}.json").write_text(json.dumps({"seeds": [0]}))
    with pytest.raises(
        SystemExit, match=r"scores/2d-synthetic-0.1-0.45/seed0/predictions: no predictions there"
    ):
        groups.recorded_rows(tmp_path, tmp_path / "results", tables.TABLE5[:2])


def test_a_work_folder_refuses_another_budget(tmp_path, monkeypatch):
    from dataclasses import replace

    import budgets
    import paper

    cpu = budgets.BUDGETS["cpu"]
    assert paper.claim_work(tmp_path, cpu) is None and (tmp_path / "budget.json").exists()
    assert paper.claim_work(tmp_path, cpu) is None  # the same settings, read back from the file
    problem = paper.claim_work(tmp_path, replace(cpu, seeds=3, points_args=("--steps", "10")))
    assert "seeds 2 → 3" in problem and "'--steps', '2000'" in problem and "fresh --work" in problem
    version = paper.GENERATOR_VERSION
    monkeypatch.setattr(paper, "GENERATOR_VERSION", version + 1)  # a new corpus: the old models are stale
    assert f"generator_version {version} → {version + 1}" in paper.claim_work(tmp_path, cpu)


def test_a_training_resumes_its_checkpoint_and_a_finished_one_is_kept(tmp_path, monkeypatch):
    """Runner.train leaves what is done to the run folder: --resume where it holds a checkpoint
    (the training refuses other settings there), nothing once summary.json says it finished."""
    import budgets
    import paper

    runner = paper.Runner(budgets.BUDGETS["cpu"], tmp_path, tmp_path / "results", 1)
    ran = []

    def fake_run(args, capture=False):  # a training that stops after its first checkpoint, then finishes
        ran.append(args[3:])
        run.mkdir(parents=True, exist_ok=True)
        (run / ("summary.json" if (run / "resume.pt").exists() else "resume.pt")).write_text("{}")
        (run / "log.csv").write_text("step,elapsed_s\n10,12.5\n")
        runner.commands.append({"command": "jpseg " + " ".join(map(str, args[3:]))})
        return ""

    monkeypatch.setattr(runner, "run", fake_run)
    run, args = tmp_path / "runs" / "points-x-s0", ["train", "points", "--steps", "10"]
    runner.train(args, run)
    assert ran == [["train", "points", "--steps", "10", "--quiet"]]
    runner.train(args, run)  # a checkpoint and no summary: resumed
    assert ran[-1] == ["train", "points", "--steps", "10", "--resume", "--quiet"]
    runner.train(args, run)  # finished: kept
    assert len(ran) == 2 and runner.commands[-1] == {
        "command": "jpseg train points --steps 10",
        "reused": True,
        "seconds": 12.5,
    }


def test_table_time_counts_each_command_once():
    """Two rows share the corpus (reused in the second) and a training that one ran with --resume."""
    a = {
        "commands": [
            {"command": "jpseg synth data --quiet", "seconds": 60.0},
            {"command": "jpseg train points --run r --resume --quiet", "seconds": 1740.0},
        ]
    }
    b = {
        "commands": [
            {"command": "jpseg synth data --quiet", "seconds": 60.0, "reused": True},
            {"command": "jpseg train points --run r", "seconds": 1740.0, "reused": True},
            {"command": "jpseg eval p --json --quiet"},
        ]
    }
    text = report.table_time("table1", {("table1", "deeplab"): a, ("table1", "ours-sfm"): b})
    assert text.startswith("Time of the rows measured: 0.5 h of wall time over 3 distinct commands")
    assert "(1 without a recorded time)" in text
    assert report.table_time("table4", {}) == ""


def test_training_seconds_reads_the_log(tmp_path):
    import paper

    (tmp_path / "log.csv").write_text("step,loss,val_miou,elapsed_s\n10,2.0,,12.5\n20,1.5,0.3,30.25\n")
    assert paper.training_seconds(tmp_path) == 30.25
    assert paper.training_seconds(tmp_path / "missing") is None


def test_border_distance_to_the_non_overlapping_window_cores():
    """Cores start 0.5 m (padding) below the room's minimum and are 1.5 m wide: borders at x, y =
    -0.5, 1.0, 2.5 ... for a room from 0."""
    import borders

    from jpseg.points.settings import WindowSettings

    xyz = np.array([[0.0, 0.0, 0.0], [1.0, 0.25, 1.0], [0.9, 1.6, 2.0], [1.75, 1.75, 0.0], [3.0, 3.0, 0.5]])
    got = borders.border_distance(xyz, WindowSettings())
    np.testing.assert_allclose(got, [0.5, 0.0, 0.1, 0.75, 0.5], atol=1e-12)


def test_texture_gain_bakes_the_fine_surface_into_the_coarse_mesh_texture():
    """A 2 x 1 m floor as a fine grid whose red grows linearly along x, decimated to its two corner
    triangles: the fine colours baked into their atlas, rendered from above, give each pixel the red
    of its x; the green stripe of the vertices at x in [0.9, 1.1], which the two triangles' corners
    do not hold, is there, and nowhere else."""
    from helpers import grid_mesh

    from jpseg.render.images import Shader
    from jpseg.render.raycast import RayCaster

    v, f, _ = grid_mesh(21, 11)  # 0.1 m steps: x 0..2, y 0..1
    v = np.column_stack([v[:, 0], v[:, 1], np.zeros(len(v))]).astype(np.float32)
    colors = np.zeros((len(v), 3), np.uint8)
    colors[:, 0] = np.round(v[:, 0] / 2 * 200).astype(np.uint8)
    colors[np.abs(v[:, 0] - 1.0) < 0.15, 1] = 250  # the vertices at x 0.9, 1.0 and 1.1
    surface = texture_gain.Surface(v, f, colors, np.zeros(len(v), np.int32))
    coarse_v = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], np.float32)
    coarse_f = np.array([[0, 1, 2], [0, 2, 3]], np.int32)
    texture = texture_gain.bake_atlas(coarse_v, coarse_f, surface, cell=64)
    k = np.array([[100.0, 0, 100], [0, 100.0, 50], [0, 0, 1]])
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])  # looking down -z
    pose[:3, 3] = [1.0, 0.5, 1.0]
    hits = RayCaster(coarse_v, coarse_f).cast(k, pose, 200, 100)
    color = Shader(coarse_f, None, texture=texture).shade(hits).color.reshape(-1, 3).astype(float)
    x = RayCaster(coarse_v, coarse_f).hit_points(hits).reshape(-1, 3)[:, 0]
    hit = hits.hit.ravel()
    assert hit.mean() > 0.9
    away = hit & (np.abs(x - 1.0) > 0.25)  # green ramps up over 0.8..0.9 (and down over 1.1..1.2)
    assert np.abs(color[away, 0] - x[away] / 2 * 200).max() <= 6  # a texel (3 cm) of red
    assert (color[away, 1] == 0).all() and (color[hit & (np.abs(x - 1.0) < 0.05), 1] > 200).all()
