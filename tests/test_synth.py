"""jpseg synth: generated scenes read back through jpseg's ScanNet readers and look like scans."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from jpseg.classes import NUM_CLASSES, VALID_CLASS_IDS
from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.io.benchmark import write_labels
from jpseg.io.mesh import read_mesh
from jpseg.io.scannet import (
    LABELS_SUFFIX,
    label_map,
    pose_is_valid,
    read_exported_poses,
    read_matrix,
    read_split,
    scene_from_path,
    split_scenes,
)
from jpseg.synth import SynthSettings, generate_dataset, generate_scene
from jpseg.synth.dataset import room_kind, split_assignment
from jpseg.synth.rooms import ROOM_KINDS, SCENE_TYPES
from jpseg.synth.scene import SynthScene, model_room

TINY = {"spacing": 0.1, "frames": 24}


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory) -> Path:
    """Six coarse scenes (one of each room type), written once for the module."""
    root = tmp_path_factory.mktemp("synth")
    generate_dataset(root, SynthSettings(6, seed=3, **TINY))
    return root


def _scenes(root: Path):
    return [scene_from_path(p) for p in sorted(root.glob("scans/scene*_00"))]


def _aligned(scene) -> np.ndarray:
    mesh = scene.read_mesh()
    a = scene.axis_alignment()
    return mesh.vertices.astype(np.float64) @ a[:3, :3].T + a[:3, 3]


def _instances(scene) -> list[tuple[str, np.ndarray]]:
    """(raw label, vertex indices) of every annotated object, from segs + aggregation."""
    segs = np.array(json.loads(scene.file("_vh_clean_2.0.010000.segs.json").read_text())["segIndices"])
    groups = json.loads(scene.file(".aggregation.json").read_text())["segGroups"]
    return [(g["label"], np.flatnonzero(np.isin(segs, g["segments"]))) for g in groups]


# ------------------------------------------------------------------------------------ file formats


def test_every_file_reads_and_labels_agree(tiny_root: Path) -> None:
    scenes = _scenes(tiny_root)
    assert [s.id for s in scenes] == [f"scene{1000 + i}_00" for i in range(6)]
    for scene in scenes:
        mesh = scene.read_mesh()
        labelled = read_mesh(scene.file(LABELS_SUFFIX))
        assert mesh.colors is not None and mesh.faces.shape[1] == 3 and mesh.num_vertices > 1000
        np.testing.assert_array_equal(labelled.vertices, mesh.vertices)
        np.testing.assert_array_equal(labelled.faces, mesh.faces)
        gt = scene.ground_truth()  # segs + aggregation, as ScanNet's exporter builds it
        np.testing.assert_array_equal(gt, labelled.labels)
        assert (gt == 0).any(), "some vertices stay unannotated, as in ScanNet"
        header = scene.mesh_path.read_bytes()[:400].decode("ascii", "replace")
        props = [line.split()[-1] for line in header.splitlines() if line.startswith("property")]
        assert props[:7] == ["x", "y", "z", "red", "green", "blue", "alpha"]
        assert (
            "format binary_little_endian 1.0" in header and "property list uchar int vertex_indices" in header
        )
        lab_header = scene.file(LABELS_SUFFIX).read_bytes()[:400].decode("ascii", "replace")
        assert "property ushort label" in lab_header
        segs = json.loads(scene.file("_vh_clean_2.0.010000.segs.json").read_text())["segIndices"]
        ids = np.unique(segs)
        assert ids.max() < mesh.num_vertices and ids[-1] - ids[0] + 1 > len(ids), (
            "vertex-index ids, not contiguous"
        )
        assert (np.asarray(segs)[ids] == ids).all(), (
            "a segment id is one of its own vertices (a union-find root)"
        )
        groups = json.loads(scene.file(".aggregation.json").read_text())["segGroups"]
        listed = np.concatenate([g["segments"] for g in groups])
        assert np.isin(listed, ids).all(), "the aggregation lists only segments that still have vertices"
        used = np.zeros(mesh.num_vertices, bool)
        used[mesh.faces.ravel()] = True
        assert used.all(), "every vertex belongs to a face"


def test_metadata_intrinsics_and_poses(tiny_root: Path) -> None:
    for scene in _scenes(tiny_root):
        meta = scene.meta()
        assert list(meta) == sorted(meta)
        for key in (
            "colorHeight",
            "colorWidth",
            "depthHeight",
            "depthWidth",
            "fx_color",
            "fx_depth",
            "mx_depth",
            "my_depth",
            "numColorFrames",
            "numDepthFrames",
            "colorToDepthExtrinsics",
            "sceneType",
        ):
            assert key in meta
        assert meta["sceneType"] in SCENE_TYPES.values()
        assert (meta["depthWidth"], meta["depthHeight"]) == ("640", "480")
        depth = read_matrix(scene.folder / "intrinsic" / "intrinsic_depth.txt")
        np.testing.assert_allclose(depth[:3, :3], [[577.870605, 0, 319.5], [0, 577.870605, 239.5], [0, 0, 1]])
        color = read_matrix(scene.folder / "intrinsic" / "intrinsic_color.txt")
        assert color[0, 2] == pytest.approx(647.75) and float(meta["fx_color"]) == pytest.approx(color[0, 0])
        poses = read_exported_poses(scene.folder / "pose")
        assert [i for i, _ in poses] == list(range(int(meta["numColorFrames"])))
        assert int(meta["numDepthFrames"]) == len(poses) == TINY["frames"]
        for _, p in poses:
            if pose_is_valid(p):
                np.testing.assert_allclose(p[:3, :3] @ p[:3, :3].T, np.eye(3), atol=1e-5)
                np.testing.assert_allclose(p[3], [0, 0, 0, 1])
            else:
                assert np.isneginf(p).all()


def test_axis_alignment_puts_floor_at_zero_and_walls_on_axes(tiny_root: Path) -> None:
    for scene in _scenes(tiny_root):
        a = scene.axis_alignment()
        assert not np.allclose(a, np.eye(4))
        np.testing.assert_allclose(a[:3, :3] @ a[:3, :3].T, np.eye(3), atol=2e-6)
        np.testing.assert_allclose(a[2, :3], [0, 0, 1], atol=1e-6)
        aligned = _aligned(scene)
        stored = scene.read_mesh().vertices
        gt = scene.ground_truth()
        floor = gt == 2
        for raw, idx in _instances(scene):
            if raw == "shower floor":  # a shower tray (top and sides 0-5 cm up), annotated as floor
                assert np.abs(aligned[idx, 2] - 0.025).max() < 0.05
                floor[idx] = False
        # warp, fusion noise and drift, and segments that take the foot of an object along: as in
        # real scans, 95 % of the floor lies within 4-10 cm of its level
        assert np.percentile(np.abs(aligned[floor, 2]), 95) < 0.1, "floor at z = 0"
        assert 0.001 < np.median(np.abs(aligned[floor, 2])) < 0.03, "millimetres of noise, cm of warp"
        spread = stored[floor, 2] - stored[floor, 2].mean()
        assert np.percentile(np.abs(spread), 95) < 0.1, "rotation is about z only"
        off_axis = []  # degrees between each wall's normal and the nearest horizontal axis
        for raw, idx in _instances(scene):
            if raw != "wall":
                continue
            pts = aligned[idx]
            normal = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)[2][-1]
            off_axis.append(np.degrees(np.arccos(min(1.0, np.abs(normal[:2]).max()))))
        # the warp and the coarse fusion of these tiny rooms tilt a short wall by degrees
        assert max(off_axis) < 10 and np.median(off_axis) < 2, off_axis


def test_split_lists_cover_the_scenes_and_work_as_a_data_root(tiny_root: Path) -> None:
    splits = {name: read_split(name, tiny_root) for name in ("train", "val", "test")}
    everything = sorted(sum(splits.values(), []))
    assert everything == [s.id for s in _scenes(tiny_root)]
    assert sum(len(v) for v in splits.values()) == len(set(everything))
    assert [s.id for s in split_scenes("val", tiny_root)] == splits["val"]
    assert split_assignment(10, 0, (0.5, 0.3, 0.2)) == split_assignment(10, 0, (0.5, 0.3, 0.2))
    sizes = {k: len(v) for k, v in split_assignment(10, 0, (0.5, 0.3, 0.2)).items()}
    assert sizes == {"train": 5, "val": 3, "test": 2}


def test_eval_of_ground_truth_against_itself_is_perfect(tiny_root: Path, tmp_path: Path) -> None:
    scenes = split_scenes("train", tiny_root)
    for scene in scenes:
        write_labels(tmp_path / "preds" / f"{scene.id}.txt", scene.ground_truth())
    result = CliRunner().invoke(
        cli, ["eval", str(tmp_path / "preds"), "--split", "train", "--data-root", str(tiny_root), "--json"]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["mean_iou"] == 1.0 and data["accuracy"] == 1.0
    ious = [c["iou"] for c in data["classes"]]
    assert all(v is None or v == 1.0 for v in ious) and sum(v == 1.0 for v in ious) >= 8


# ------------------------------------------------------------------------------------ content


def test_room_types_cycle_and_raw_categories_map_to_their_classes(tiny_root: Path) -> None:
    for block in range(3):
        assert sorted(room_kind(7, block * 6 + i) for i in range(6)) == sorted(ROOM_KINDS)
    lmap = label_map()
    for scene in _scenes(tiny_root):
        gt = scene.ground_truth()
        for raw, idx in _instances(scene):
            assert (gt[idx] == lmap[raw]).all()
    assert (
        lmap["shower curtain"] == 28 and lmap["curtain"] == 16 and lmap["desk"] == 14 and lmap["table"] == 7
    )


def test_context_rules_over_many_tiny_rooms() -> None:
    """Shower curtains only in bathrooms, pictures flat on a wall, every benchmark class appears
    (in the modelled rooms: what a scan can keep of them is tested below)."""
    seen: set[int] = set()
    pictures = 0
    for i in range(18):
        kind = ROOM_KINDS[i % 6]
        room = model_room(kind, np.random.default_rng([11, i]), **TINY)
        labels = room.labels
        seen |= set(np.unique(labels).tolist())
        if kind != "bathroom":
            assert 28 not in labels and 36 not in labels
        a = room.axis_alignment
        aligned = room.model.vertices @ a[:3, :3].T + a[:3, 3]
        walls = aligned[labels == 1]
        planes = [
            (axis, v)
            for axis in (0, 1)
            for v in np.unique(np.round(walls[:, axis], 2))
            if (np.abs(walls[:, axis] - v) < 0.01).sum() > 50
        ]
        for inst, raw in enumerate(room.instances):
            if raw is None or label_map()[raw] != 11:
                continue
            pts = aligned[room.instance == inst]
            dist = min(np.abs(pts[:, axis] - v).max() for axis, v in planes)
            # the wall and its picture waver together by up to 2.5 cm about the wall's plane
            assert dist < 0.06, f"picture {dist:.3f} m from the nearest wall"
            pictures += 1
    assert pictures >= 10
    assert set(VALID_CLASS_IDS) <= seen, sorted(set(VALID_CLASS_IDS) - seen)
    assert {0, 22, 40} <= seen


@pytest.mark.slow
def test_normal_scenes_have_scan_density_and_poses_that_look_at_the_room(tmp_path: Path) -> None:
    from jpseg.render.raycast import RayCaster

    for i, kind in enumerate(("bathroom", "office")):
        scene = generate_scene("scene1000_00", kind, np.random.default_rng([5, i]))
        n = len(scene.vertices)
        assert 30_000 <= n <= 400_000
        v, f = scene.vertices.astype(np.float64), scene.faces
        edges = np.linalg.norm(v[f] - v[np.roll(f, 1, axis=1)], axis=2).ravel()
        assert 0.018 < np.median(edges) < 0.04
        assert np.mean((edges > 0.007) & (edges < 0.06)) > 0.9, "decimated: uneven, but about 2-4 cm"
        assert np.percentile(edges, 99) < 0.09
        valid = np.isfinite(scene.poses).all(axis=(1, 2))
        poses = scene.poses[valid]
        assert valid.mean() > 0.8 and len(poses) >= 200
        a = scene.axis_alignment
        heights = (poses[:, :3, 3] @ a[:3, :3].T + a[:3, 3])[:, 2]
        assert heights.min() >= 0.79 and heights.max() <= 1.81 and np.median(heights) > 1.2
        rays = np.concatenate([poses[:, :3, 3], poses[:, :3, 2]], axis=1)
        hits = RayCaster(scene.vertices, scene.faces).cast_rays(rays.astype(np.float32))
        # most principal rays hit the mesh; the rest leave through holes, windows, open doors, unscanned
        # wall tops (often below 2 m) and stretches
        assert hits.hit.mean() > 0.65, "principal rays hit the scene"
        aligned = scene.vertices.astype(np.float64) @ a[:3, :3].T + a[:3, 3]
        size = aligned.max(axis=0) - aligned.min(axis=0)
        assert np.median(hits.depth[hits.hit]) < np.linalg.norm(size[:2])
        depth_k = np.array([[577.870605, 0, 319.5], [0, 577.870605, 239.5], [0, 0, 1]])
        seen = np.zeros(n, bool)
        caster = RayCaster(scene.vertices, scene.faces)
        for pose in poses[::40]:
            view = caster.cast(depth_k, pose, 640, 480)
            seen[scene.faces[view.triangle[view.hit]].ravel()] = True
        assert seen.mean() > 0.4, "a fifth of the frames sees most of what was fused"


@pytest.mark.slow
def test_twenty_scenes_statistics(tmp_path: Path) -> None:
    summary = generate_dataset(tmp_path, SynthSettings(20, seed=0))
    counts = np.array([s["vertices"] for s in summary["scenes"].values()])
    assert counts.min() >= 30_000 and counts.max() <= 400_000
    assert 100_000 <= np.median(counts) <= 200_000
    present = np.zeros(41, int)
    lost = []
    for scene in _scenes(tmp_path):
        lost.append(np.mean([not pose_is_valid(p) for _, p in read_exported_poses(scene.folder / "pose")]))
        gt = scene.ground_truth()
        present += np.bincount(gt, minlength=41) > 0
        if 28 in gt:
            assert scene.meta()["sceneType"] == "Bathroom"
    assert (present[list(VALID_CLASS_IDS)] > 0).sum() == NUM_CLASSES
    assert sum(f > 0 for f in lost) >= 5 and max(lost) < 0.15, "some scans lose tracking for a few frames"


# ------------------------------------------------------------------------------------ the simulated scan


@pytest.fixture(scope="module")
def scanned() -> SynthScene:
    """One small room, modelled and scanned (coarse: 8 cm grid, 3.2 cm voxels, 60 frames)."""
    return generate_scene("scene1000_00", "office", np.random.default_rng([4, 2]), spacing=0.08, frames=60)


def test_the_fused_room_lies_on_the_modelled_room_where_seen_and_has_holes_where_not(scanned) -> None:
    from scipy.spatial import cKDTree

    from jpseg.render.raycast import RayCaster
    from jpseg.synth.scan import DEPTH_INTRINSIC, fusion_camera, nearest_faces, voxel_for

    model, fused = scanned.room.model, scanned.vertices.astype(np.float64)
    _, distance = nearest_faces(model, fused)
    assert np.median(distance) < 0.012 and np.percentile(distance, 95) < 0.05, "on the modelled surface"
    # what the fused frames' rays hit (brute force over every tracked frame) against what is fused
    k, size = fusion_camera(voxel_for(0.08), DEPTH_INTRINSIC)
    caster = RayCaster(model.vertices, model.faces)
    hit = np.zeros(len(model.faces), bool)
    poses = scanned.room.poses
    for pose in poses[np.isfinite(poses).all(axis=(1, 2))]:
        hits = caster.cast(k, pose, *size)
        hit[hits.triangle[hits.hit & (hits.depth < 3.0)]] = True
    centres = model.vertices[model.faces].mean(axis=1)
    near = cKDTree(fused).query(centres, distance_upper_bound=0.06)[0] < 0.06
    area = np.linalg.norm(
        np.cross(*(model.vertices[model.faces[:, 1:]] - centres[:, None]).transpose(1, 0, 2)), axis=1
    )
    assert (area * near)[hit].sum() / area[hit].sum() > 0.75, "most of what the sensor saw is fused"
    assert (area * near)[~hit].sum() / area[~hit].sum() < 0.3, "what it never saw is a hole"
    assert 10_000 > len(fused) > 1000


def test_the_fused_room_is_one_surface_and_its_labels_come_from_the_modelled_room(scanned) -> None:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    n, f = len(scanned.vertices), scanned.faces
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    _, piece = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)))
    assert np.bincount(piece).max() / n > 0.8, "objects fused into the floor and walls"
    # an independent label transfer: the nearest modelled vertex's class, voted per segment
    nearest = cKDTree(scanned.room.model.vertices).query(scanned.vertices)[1]
    votes = scanned.room.labels[nearest]
    annotated = scanned.labels > 0
    assert annotated.mean() > 0.8
    seg_ids, index = np.unique(scanned.segments, return_inverse=True)
    counts = np.zeros((len(seg_ids), 41))
    np.add.at(counts, (index, votes), 1)
    majority = counts.argmax(axis=1)[index]
    assert (majority[annotated] == scanned.labels[annotated]).mean() > 0.9
    assert len(seg_ids) > 20 and np.bincount(index).min() >= 20, "segments of 20 vertices or more"


def test_synthetic_views_cover_nearly_every_vertex(tmp_path: Path) -> None:
    """Only what a scanner saw is kept, so the paper's greedy synthetic views see >= 95 % of a
    scene's vertices (issue 4; this scene gave 88 % before the visibility step). Recounted from the
    written poses with a fresh ray caster."""
    from jpseg.render.options import RenderOptions
    from jpseg.render.raycast import RayCaster
    from jpseg.render.views import read_view_set
    from jpseg.stages.render import run as render_scene

    generate_dataset(tmp_path / "data", SynthSettings(1, seed=0, spacing=0.06))
    scene = scene_from_path(tmp_path / "data" / "scans" / "scene1000_00")
    views = read_view_set(render_scene(scene, tmp_path / "out", RenderOptions(width=160, height=120)).dir)
    mesh = scene.read_mesh()
    caster = RayCaster(mesh.vertices, mesh.faces)
    seen = np.zeros(mesh.num_vertices, bool)
    for name in views.names:
        hits = caster.cast(views.intrinsic, views.pose(name), views.width, views.height)
        seen[mesh.faces[hits.triangle[hits.hit]].ravel()] = True
    assert seen.mean() >= 0.95 and abs(seen.mean() - views.meta["coverage"]) < 1e-9


# ------------------------------------------------------------------------------------ reruns and CLI


def test_same_seed_same_bytes_and_reruns_skip(tmp_path: Path) -> None:
    settings = SynthSettings(2, seed=9, **TINY)
    generate_dataset(tmp_path / "a", settings)
    generate_dataset(tmp_path / "b", settings, workers=2)  # two processes, scenes done in any order
    files_a = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) > 40
    for rel in files_a:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    mesh = tmp_path / "a" / "scans" / "scene1000_00" / "scene1000_00_vh_clean_2.ply"
    before = mesh.stat().st_mtime_ns
    again = generate_dataset(tmp_path / "a", settings)
    assert again["skipped"] == 2 and again["generated"] == 0 and mesh.stat().st_mtime_ns == before
    more = generate_dataset(tmp_path / "a", SynthSettings(3, seed=9, **TINY))
    assert more["generated"] == 1 and more["skipped"] == 2
    with pytest.raises(InputError, match="other settings .*seed 9.*now .*seed 10"):
        generate_dataset(tmp_path / "a", SynthSettings(2, seed=10, **TINY))
    with pytest.raises(InputError, match="other settings"):
        generate_dataset(tmp_path / "a", SynthSettings(2, seed=9, spacing=0.3, frames=TINY["frames"]))
    assert mesh.stat().st_mtime_ns == before, "a refused run writes nothing"
    forced = generate_dataset(tmp_path / "a", SynthSettings(2, seed=10, **TINY), force=True)
    assert forced["generated"] == 2
    assert (tmp_path / "a" / "scans" / "scene1000_00" / "scene1000_00.txt").read_bytes() != (
        tmp_path / "b" / "scans" / "scene1000_00" / "scene1000_00.txt"
    ).read_bytes()


def test_workers_stop_on_sigterm_with_one_line_and_a_rerun_completes_the_same_bytes(tmp_path: Path) -> None:
    out, reference = tmp_path / "data", tmp_path / "reference"
    args = ["synth", str(out), "--scenes", "4", "--seed", "3", "--spacing", "0.1", "--frames", "24"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "jpseg", *args, "--workers", "2", "-q"], stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 120
    while not (out / "synth.json").is_file() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)  # (stopped after its first scene, the others in progress or waiting)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 143 and len(err.strip().splitlines()) == 1, err
    assert "terminated" in err
    done = len(json.loads((out / "synth.json").read_text())["scenes"])
    assert 1 <= done < 4
    rerun = subprocess.run(
        [sys.executable, "-m", "jpseg", *args, "--workers", "2", "--json"], capture_output=True
    )
    assert rerun.returncode == 0 and json.loads(rerun.stdout)["skipped"] == done
    generate_dataset(reference, SynthSettings(4, seed=3, spacing=0.1, frames=24))
    files = sorted(p.relative_to(reference) for p in reference.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    for rel in files:
        assert (out / rel).read_bytes() == (reference / rel).read_bytes(), rel


def test_cli(tmp_path: Path) -> None:
    runner = CliRunner()
    out = tmp_path / "data"
    args = ["synth", str(out), "--scenes", "2", "--seed", "1", "--spacing", "0.12", "--frames", "5"]
    result = runner.invoke(cli, [*args, "--json"])
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["generated"] == 2 and set(data["scenes"]) == {"scene1000_00", "scene1001_00"}
    assert (out / "scannetv2_train.txt").is_file()
    result = runner.invoke(cli, [*args, "-q"])
    assert result.exit_code == 0 and result.output == ""
    assert sorted(p.name for p in (out / "scans").iterdir()) == ["scene1000_00", "scene1001_00"]
    assert not list(out.glob("scene*")), "scenes live under scans/, as ScanNet ships them"
    other = [*args[:5], "2", *args[6:]]  # --seed 2
    bad = runner.invoke(cli, other)
    assert bad.exit_code == 1 and len(bad.output.strip().splitlines()) == 1
    assert "other settings" in bad.output and "--force" in bad.output
    assert runner.invoke(cli, [*other, "--force", "-q"]).exit_code == 0
    bad = runner.invoke(cli, ["synth", str(tmp_path / "x"), "--train", "0.9", "--val", "0.3"])
    assert (
        bad.exit_code == 2
        and "Invalid value for '--train/--val/--test'" in bad.output
        and "sum to 1" in bad.output
    )
    assert len(bad.output.strip().splitlines()) == 1
    (tmp_path / "file").write_text("x")
    bad = runner.invoke(cli, ["synth", str(tmp_path / "file"), "--scenes", "1"])
    assert bad.exit_code == 1 and "not a folder" in bad.output
    bad = runner.invoke(cli, ["synth", str(tmp_path / "file" / "below"), "--scenes", "1"])
    assert bad.exit_code == 1 and "cannot create the output folder" in bad.output
    assert runner.invoke(cli, ["synth", str(tmp_path / "y"), "--seed", "-1"]).exit_code == 2


def test_sens_stream_is_the_sensor_seeing_the_modelled_room(tmp_path: Path) -> None:
    """The .sens frames are the scan's sensor frames: depth of the modelled room from the true
    poses, noisy and with holes, colour as auto-exposed; the poses are the estimates the mesh was
    fused with, and the mesh lies where the depth says."""
    from jpseg.io.sens import SensFile
    from jpseg.render.raycast import RayCaster

    generate_dataset(tmp_path, SynthSettings(1, seed=2, sens=True, spacing=0.1, frames=4))
    scene = generate_scene("scene1000_00", room_kind(2, 0), np.random.default_rng([2, 0]), 0.1, 4)
    folder = tmp_path / "scans" / "scene1000_00"
    sens = SensFile(folder / "scene1000_00.sens")
    h = sens.header
    assert (h.color_width, h.color_height, h.depth_width, h.depth_height) == (1296, 968, 640, 480)
    assert h.num_frames == 4
    assert (h.color_compression, h.depth_compression, h.depth_shift) == ("jpeg", "zlib_ushort", 1000.0)
    np.testing.assert_allclose(
        h.intrinsic_depth, read_matrix(folder / "intrinsic" / "intrinsic_depth.txt"), atol=1e-4
    )
    mesh = scene_from_path(folder).read_mesh()
    model = RayCaster(scene.room.model.vertices, scene.room.model.faces)
    fused = RayCaster(mesh.vertices, mesh.faces)
    k = h.intrinsic_depth[:3, :3]
    for i, ((_, pose), frame) in enumerate(
        zip(read_exported_poses(folder / "pose"), (sens.frame(k) for k in range(4)), strict=True)
    ):
        if not pose_is_valid(pose):
            assert not frame.pose_valid
            continue
        np.testing.assert_allclose(frame.camera_to_world, pose, atol=2e-6)
        np.testing.assert_allclose(pose, scene.poses[i], atol=2e-6)
        drift = np.linalg.norm(pose[:3, 3] - scene.room.poses[i][:3, 3])
        assert drift < 0.03, "the estimate drifts by millimetres to a centimetre or two"
        depth = sens.depth(frame).astype(np.float64) / 1000.0
        truth = model.cast(k, scene.room.poses[i], 640, 480).depth
        returned = depth > 0
        hit = np.isfinite(truth)
        assert 0.5 < returned.sum() / hit.sum() < 0.99, "the sensor returns most, not all, of the depth"
        assert not (returned & ~hit).any(), "no depth where nothing is"
        near = returned & (truth < 2.0)
        error = np.abs(depth - truth)[near]
        assert 0.0005 < np.median(error) < 0.01 and np.percentile(error, 80) < 0.03
        seen = fused.cast(k, pose, 640, 480).depth
        both = returned & np.isfinite(seen) & (truth < 3.0)
        assert np.median(np.abs(seen - depth)[both]) < 0.03, "the mesh lies where the depth says"
        color = sens.color(frame)
        assert color.shape == (968, 1296, 3) and color.std() > 5


def test_refuses_to_replace_split_lists_it_did_not_write(tmp_path):
    from click.testing import CliRunner

    from jpseg.cli.main import cli

    (tmp_path / "scannetv2_val.txt").write_text("scene0011_00\n")
    res = CliRunner().invoke(
        cli, ["synth", str(tmp_path), "--scenes", "1", "--spacing", "0.2", "--frames", "20"]
    )
    assert res.exit_code == 1 and "did not write" in res.stderr
    assert (tmp_path / "scannetv2_val.txt").read_text() == "scene0011_00\n"


# ------------------------------------------------------------------------------ v5 geometry and colour


def test_rounded_box_lies_on_its_rounded_surface_and_sags_by_its_amount() -> None:
    """Every vertex of a 1 x 0.6 x 0.4 box rounded by 5 cm lies 5 cm from the inner box (the box
    shrunk by 5 cm), its normal points away from it; a 3 cm sag lowers the top's centre by 3 cm and
    leaves its rim and the bottom where they were."""
    from jpseg.synth.appearance import Material
    from jpseg.synth.parts import Box, box_surfaces

    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.6, 0.4])
    round_box = Box(tuple(lo), tuple(hi), Material((0.5, 0.5, 0.5)), rounding=0.05)
    for s in box_surfaces(round_box, 0.02, set()):
        inner = np.clip(s.points, lo + 0.05, hi - 0.05)
        np.testing.assert_allclose(np.linalg.norm(s.points - inner, axis=1), 0.05, atol=1e-9)
        np.testing.assert_allclose(s.normals, (s.points - inner) / 0.05, atol=1e-9)
    sagging = Box(tuple(lo), tuple(hi), Material((0.5, 0.5, 0.5)), sag=0.03)
    top = box_surfaces(sagging, 0.02, set())[4]  # +z
    assert np.allclose(top.normals, [0, 0, 1])
    centre = np.argmin(np.linalg.norm(top.points[:, :2] - [0.5, 0.3], axis=1))
    assert top.points[centre, 2] == pytest.approx(0.37, abs=1e-3)
    rim = (top.points[:, 0] < 1e-9) | (top.points[:, 1] > 0.6 - 1e-9)
    np.testing.assert_allclose(top.points[rim, 2], 0.4)
    bottom = box_surfaces(sagging, 0.02, set())[5]  # -z
    np.testing.assert_allclose(bottom.points[:, 2], 0.0)


def test_lighting_darkens_corners_and_shadows_and_blur_keeps_flat_colours() -> None:
    """On a floor with a wall along x = 0 and a 0.4 m cube, ambient occlusion is lower at the wall's
    foot than in the open; a lamp behind the cube lights the far side of the floor less; blurring a
    constant colour keeps it."""
    from jpseg.synth.lighting import Light, Occupancy, ambient_occlusion, blur, direct
    from jpseg.synth.meshing import breakpoints, plane

    g = breakpoints(3.0, 0.04)
    floor = plane(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), g, g)
    wall = plane(np.zeros(3), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), g, g)
    cube = [
        plane(
            np.array([1.5, 1.3, 0]),
            np.array([0, 1.0, 0]),
            np.array([0, 0, 1.0]),
            *[breakpoints(0.4, 0.04)] * 2,
        ),
        plane(
            np.array([1.3, 1.3, 0.4]),
            np.array([1.0, 0, 0]),
            np.array([0, 1.0, 0]),
            *[breakpoints(0.4, 0.04)] * 2,
        ),
    ]
    points = np.concatenate([floor.points, wall.points, *[c.points for c in cube]])
    occ = Occupancy(points)
    p = np.array([[0.02, 1.5, 0.0], [2.5, 2.5, 0.0]])
    n = np.array([[0.0, 0, 1], [0.0, 0, 1]])
    ao = ambient_occlusion(occ, p, n)
    assert ao[0] < ao[1] - 0.1 and ao[1] > 0.9
    lamp = Light(np.array([2.5, 1.5, 0.3]), np.ones(3), 2.0, None, 0.02)
    shadowed, lit = np.array([[1.0, 1.5, 0.0]]), np.array([[2.5, 0.5, 0.0]])  # both 1.5 m from the lamp
    rng = np.random.default_rng(0)
    assert direct(occ, shadowed, n[:1], lamp, rng)[0] < 0.5 * direct(occ, lit, n[:1], lamp, rng)[0]
    flat = np.full((len(floor.points), 3), 0.4)
    np.testing.assert_allclose(blur(flat, floor.faces, 2), 0.4)
    spike = flat.copy()
    spike[len(spike) // 2] = 1.0
    out = blur(spike, floor.faces, 1)[:, 0]
    # the spike's six faces each average it with two 0.4 corners: (1 + 0.4 + 0.4) / 3 = 0.6
    assert out[len(spike) // 2] == pytest.approx(0.6) and out.max() == pytest.approx(0.6)
    assert 5 <= (out > 0.41).sum() <= 7, "it spread to its neighbours"


def test_clutter_carries_nyu40_ids_outside_the_benchmark() -> None:
    """A generated room holds clutter labelled with its nyu40 ids (pillows, boxes, books, lamps,
    ceiling, ...) and unannotated (id 0) props."""
    seen: set[int] = set()
    for i, kind in enumerate(("bedroom", "living room", "office")):
        room = model_room(kind, np.random.default_rng([21, i]), spacing=0.08, frames=24)
        seen |= set(np.unique(room.labels).tolist())
        annotated = {raw for raw in room.instances if raw is not None}
        assert annotated <= set(label_map()), annotated - set(label_map())
    outside = seen - set(VALID_CLASS_IDS)
    assert 0 in outside and 40 in outside and len(outside & {15, 18, 21, 22, 23, 29, 35, 37, 38}) >= 4, (
        outside
    )


def test_recolouring_changes_a_share_of_objects_and_keeps_their_texture() -> None:
    """About a fifth of the objects (a tenth of walls and floors) get a new colour; a recoloured
    object's texture (luminance relative to its mean) survives, the others are untouched."""
    from jpseg.synth.scene import _recolour

    rng = np.random.default_rng(0)
    objects = 400
    instance = np.repeat(np.arange(objects + 2), 30)
    pattern = 1.0 + 0.2 * np.sin(np.arange(len(instance)))  # a texture within every object
    albedo = np.clip(np.array([0.6, 0.5, 0.4]) * pattern[:, None], 0, 1)
    names = ["wall", "floor"] + ["chair"] * objects
    out = _recolour(albedo, instance, names, rng)
    changed = np.array(
        [not np.allclose(out[instance == i], albedo[instance == i]) for i in range(objects + 2)]
    )
    assert 0.14 < changed[2:].mean() < 0.26  # 80 of 400 expected
    luma = lambda c: c @ np.array([0.299, 0.587, 0.114])  # noqa: E731
    for i in np.flatnonzero(changed)[:20]:
        m = instance == i
        if out[m].max() < 1.0:  # not clipped: the texture is the same up to a factor
            np.testing.assert_allclose(
                luma(out[m]) / luma(out[m]).mean(), pattern[m] / pattern[m].mean(), rtol=1e-9
            )


def test_baked_colours_are_warm_on_average_and_rarely_clip() -> None:
    """Grey surfaces under a bright lamp: over many scans the cast is warm (R/G > 1, B/G < 1, as in
    real scans, R/G 1.12 and B/G 0.85 pooled), some scans neutral or cool, and the auto exposure
    leaves at most a few per cent of the vertices with a channel at 255."""
    from jpseg.synth.lighting import Light, bake
    from jpseg.synth.meshing import breakpoints, plane

    g = breakpoints(2.0, 0.05)
    floor = plane(np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), g, g)
    n = len(floor.points)
    normals = np.tile([0.0, 0.0, 1.0], (n, 1))
    albedo = np.full((n, 3), 0.6)
    lamp = Light(np.array([1.0, 1.0, 0.5]), np.full(3, 3.0), 1.0, None, 0.1)
    rg, bg, clipped = [], [], []
    for seed in range(24):
        rgb = bake(
            floor.points,
            normals,
            floor.faces,
            albedo,
            np.zeros(n, np.int64),
            [lamp],
            np.random.default_rng(seed),
        ).astype(np.float64)
        rg.append(rgb[:, 0].mean() / rgb[:, 1].mean())
        bg.append(rgb[:, 2].mean() / rgb[:, 1].mean())
        clipped.append((rgb.max(axis=1) == 255).mean())
    assert np.mean(rg) > 1.02 and np.mean(bg) < 0.98  # a neutral balance gives 1.0 and 1.0
    assert min(rg) < 1.02 or max(bg) > 0.98, "some scans are neutral or cool"
    assert np.median(clipped) < 0.03
