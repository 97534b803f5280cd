"""ScanNet layout: label map, ground truth from segs + aggregation, metadata, splits, scene lookup."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from helpers import write_scannet_scene

from jpseg.errors import InputError, OptionError
from jpseg.io.mesh import write_ply
from jpseg.io.scannet import (
    ground_truth_from_aggregation,
    label_map,
    read_exported_poses,
    read_label_map_text,
    read_split,
    resolve_scenes,
    scene_from_path,
    split_scenes,
)


def test_label_map_is_the_pinned_15_column_tsv():
    m = label_map()
    assert len(m) == 607
    assert (m["wall"], m["chair"], m["refrigerator"], m["stack of chairs"], m["ceiling"]) == (
        1,
        5,
        24,
        40,
        22,
    )
    assert read_label_map_text("id\traw_category\tnyu40id\r\n1\twall\t1\r\n") == {"wall": 1}


def test_ground_truth_follows_first_appearance_order(tmp_path):
    # "chair" appears first (group 0) and again later (group 2, segment 20 shared with "table").
    # ScanNet's exporter (Python 3) writes all chair segments, then all table ones: 20 -> table (7).
    segs = {"segIndices": [10, 10, 20, 30, 30, 40]}
    agg = {
        "segGroups": [
            {"label": "chair", "segments": [10]},
            {"label": "table", "segments": [20, 30]},
            {"label": "chair", "segments": [20]},
        ]
    }
    (tmp_path / "s.json").write_text(json.dumps(segs))
    (tmp_path / "a.json").write_text(json.dumps(agg))
    assert ground_truth_from_aggregation(tmp_path / "s.json", tmp_path / "a.json").tolist() == [
        5,
        5,
        7,
        7,
        7,
        0,
    ]
    agg["segGroups"].append({"label": "no such thing", "segments": [40]})
    (tmp_path / "a.json").write_text(json.dumps(agg))
    with pytest.raises(InputError, match="not in the ScanNet label map"):
        ground_truth_from_aggregation(tmp_path / "s.json", tmp_path / "a.json")


def test_scene_folder_ground_truth_meta_and_alignment(tmp_path, scene_labels):
    folder = write_scannet_scene(tmp_path, "scene0000_00", scene_labels)
    scene = scene_from_path(folder)
    assert scene.id == "scene0000_00" and scene.mesh_path.name == "scene0000_00_vh_clean_2.ply"
    assert np.array_equal(scene.ground_truth(), scene_labels)
    assert scene.meta()["sceneType"] == "Bedroom / Hotel"
    assert scene.axis_alignment().tolist()[0] == [0, -1, 0, 1]
    (folder / "scene0000_00.aggregation.json").unlink()
    assert np.array_equal(scene.ground_truth(), scene_labels)  # labels.ply fallback
    assert scene_from_path(folder / "scene0000_00_vh_clean_2.ply").folder == folder


def test_splits_and_data_roots(tmp_path, scene_labels):
    val = read_split("val")
    assert len(val) == 312 and val[0].startswith("scene")
    with pytest.raises(OptionError, match="unknown split 'valid'"):
        read_split("valid")
    write_scannet_scene(tmp_path / "scans", "scene1000_00", scene_labels)
    (tmp_path / "scannetv2_val.txt").write_text("scene1000_00\n")
    assert [s.id for s in split_scenes("val", tmp_path)] == ["scene1000_00"]
    (tmp_path / "scannetv2_val.txt").write_text("scene1000_00\nscene1001_00\n")
    with pytest.raises(InputError, match="scene1001_00 not found"):
        split_scenes("val", tmp_path)


def test_split_files_name_only_plain_scene_ids(tmp_path, scene_labels):
    """A split file's lines name folders under the data root: a path out of it or bytes that are
    not text are refused, naming the file."""
    write_scannet_scene(tmp_path / "scans", "scene1000_00", scene_labels)
    split = tmp_path / "scannetv2_train.txt"
    for data, message in [
        (b"scene1000_00\n../../elsewhere/scene1001_00\n", "scene 2: scene id '../../elsewhere"),
        (b"scene1000_00\n\xff\n", "byte 13 is not UTF-8"),
        (b"predictions\n", "the name of jpseg's own predictions/ folder"),
    ]:
        split.write_bytes(data)
        with pytest.raises(InputError, match=f"^{split}: .*{re.escape(message)}"):
            split_scenes("train", tmp_path)
    split.write_bytes(b"\n \n")  # what jpseg synth writes for a split that gets no scene: no scenes, no error
    assert split_scenes("train", tmp_path) == []
    for name, hint in [("predictions.ply", "name it with --id NAME"), ("reports", "rename the folder")]:
        path = tmp_path / name
        write_ply(
            path,
            {"x": np.zeros(3, np.float32), "y": np.ones(3, np.float32), "z": np.arange(3, dtype=np.float32)},
            np.array([[0, 1, 2]]),
        )
        if name == "reports":  # a scene folder of that name
            path.rename(tmp_path / "m.ply")
            path.mkdir()
            (tmp_path / "m.ply").rename(path / "reports_vh_clean_2.ply")
        with pytest.raises(InputError, match=f"own {path.stem}/ folder: {hint}"):
            scene_from_path(path)


def test_resolve_scenes_globs_and_duplicates(tmp_path, scene_labels):
    for sid in ("scene1000_00", "scene1001_00"):
        write_scannet_scene(tmp_path, sid, scene_labels)
    assert [s.id for s in resolve_scenes([str(tmp_path / "scene*")])] == ["scene1000_00", "scene1001_00"]
    with pytest.raises(InputError, match="given twice"):
        resolve_scenes([str(tmp_path / "scene1000_00"), str(tmp_path / "scene1000_00")])
    with pytest.raises(InputError, match="matches nothing"):
        resolve_scenes([str(tmp_path / "nothing*")])


def test_exported_poses_sorted_numerically_with_invalid_flagged(tmp_path):
    (tmp_path / "pose").mkdir()
    for i in (0, 20, 100):
        m = np.eye(4)
        m[0, 3] = i
        text = "\n".join(" ".join("-inf" if i == 20 else f"{x:f}" for x in row) for row in m)
        (tmp_path / "pose" / f"{i}.txt").write_text(text)
    poses = read_exported_poses(tmp_path / "pose")
    assert [i for i, _ in poses] == [0, 20, 100]
    assert poses[2][1][0, 3] == 100 and np.isinf(poses[1][1]).all()
