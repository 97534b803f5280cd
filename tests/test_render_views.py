"""Cameras, images, coverage selection and the render stage on hand-built scenes."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from click.testing import CliRunner
from scipy.spatial import cKDTree

from jpseg.classes import palette_colors
from jpseg.cli.main import cli
from jpseg.errors import InputError
from jpseg.io.mesh import ply_fields, read_mesh, write_ply
from jpseg.io.scannet import format_matrix, scene_from_path
from jpseg.io.sens import SensFrame, SensHeader, encode_color, encode_depth, write_sens
from jpseg.render import views as views_module
from jpseg.render.cameras import look_at, scale_intrinsic, scan_camera, sfm_poses, synthetic_poses
from jpseg.render.coverage import greedy_coverage
from jpseg.render.images import Shader, depth_mm
from jpseg.render.options import RenderOptions
from jpseg.render.preview import preview_camera, render_preview
from jpseg.render.raycast import RayCaster, pinhole_rays
from jpseg.render.views import read_view_set
from jpseg.stages.render import render_stamp
from jpseg.stages.render import run as render_scene

ALIGN = np.array([[0.0, -1.0, 0.0, 4.0], [1.0, 0.0, 0.0, -1.0], [0.0, 0.0, 1.0, 0.2], [0.0, 0.0, 0.0, 1.0]])
K640 = np.array([[577.87, 0.0, 319.5], [0.0, 577.87, 239.5], [0.0, 0.0, 1.0]])


# ----------------------------------------------------------------------------------------- cameras


def test_scale_intrinsic_keeps_pixel_centres():
    k = np.array([[100.0, 0.0, 49.5], [0.0, 80.0, 39.5], [0.0, 0.0, 1.0]])
    half = scale_intrinsic(k, (100, 80), (50, 40))
    np.testing.assert_allclose(half, [[50.0, 0.0, 24.5], [0.0, 40.0, 19.5], [0.0, 0.0, 1.0]])
    # ScanNet colour (1296 x 968) to 640 x 480: the optical centre stays at the same relative place.
    color = np.array([[1170.19, 0.0, 647.75], [0.0, 1170.19, 483.75], [0.0, 0.0, 1.0]])
    small = scale_intrinsic(color, (1296, 968), (640, 480))
    assert small[0, 0] == pytest.approx(1170.19 * 640 / 1296)
    assert (small[0, 2] + 0.5) / 640 == pytest.approx((647.75 + 0.5) / 1296)
    assert (small[1, 2] + 0.5) / 480 == pytest.approx((483.75 + 0.5) / 968)


def test_synthetic_poses_follow_the_paper():
    rng = np.random.default_rng(0)
    aligned = rng.uniform([0, 0, 0], [5.0, 3.0, 2.7], size=(500, 3))
    aligned[0], aligned[1] = (0, 0, 0), (5.0, 3.0, 2.7)
    stored = (aligned - ALIGN[:3, 3]) @ ALIGN[:3, :3]  # ALIGN maps stored -> aligned
    syn = synthetic_poses(stored, ALIGN)
    assert syn.poses.shape == (2700, 4, 4) and syn.params.shape == (2700, 5)
    poses = ALIGN @ syn.poses  # back in the aligned frame
    centres = poses[:, :3, 3]
    np.testing.assert_allclose(np.unique(centres[:, 0].round(6)), 0.25 + 0.5 * np.arange(10), atol=1e-6)
    np.testing.assert_allclose(np.unique(centres[:, 1].round(6)), 0.15 + 0.3 * np.arange(10), atol=1e-6)
    np.testing.assert_allclose(np.unique(centres[:, 2].round(6)), [1.5, 2.0, 2.5], atol=1e-6)
    rot = poses[:, :3, :3]
    np.testing.assert_allclose(rot @ rot.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rot.shape), atol=1e-9)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-9)
    np.testing.assert_allclose(rot[:, 2, 0], 0.0, atol=1e-9)  # image rows stay horizontal
    forward, down = rot[:, :, 2], rot[:, :, 1]
    h, ix, iy, att, az = syn.params.T
    np.testing.assert_allclose(forward[:, 2], np.sin(np.radians(att)), atol=1e-9)  # +30 looks up
    assert np.all(down[:, 2] < 0)
    expected_xy = (
        np.stack([-np.sin(np.radians(az)), np.cos(np.radians(az))], 1) * np.cos(np.radians(att))[:, None]
    )
    np.testing.assert_allclose(forward[:, :2], expected_xy, atol=1e-9)  # azimuth 0 looks along +y
    assert len({tuple(p) for p in syn.params.tolist()}) == 2700


def _pose_folder(tmp: Path, frames: list[int], invalid: set[int]) -> Path:
    folder = tmp / "scene1001_00"
    (folder / "pose").mkdir(parents=True)
    broken = [np.full((4, 4), -np.inf), np.zeros((4, 4)), np.diag([2.0, 2, 2, 1]), np.diag([1.0, 1, -1, 1])]
    for f in frames:  # invalid: lost tracking (-inf), all zeros, a scaling, a reflection, in turn
        pose = (
            broken[sorted(invalid).index(f) % len(broken)]
            if f in invalid
            else look_at(np.array([f * 0.01, 0, 1.0]), np.array([1.0, 5, 1]))
        )
        (folder / "pose" / f"{f}.txt").write_text(format_matrix(pose))
    v, faces = _quad()
    write_ply(folder / "scene1001_00_vh_clean_2.ply", ply_fields(v), faces)
    return folder


def test_sfm_poses_every_nth_frame_skipping_invalid(tmp_path):
    folder = _pose_folder(tmp_path, list(range(100)), invalid={20, 40, 60, 80})
    sfm = sfm_poses(scene_from_path(folder), frame_skip=20)
    assert sfm.frames == [0] and sfm.scheduled == 5 and sfm.invalid == 4  # none of the four kinds passes
    folder = _pose_folder(tmp_path / "b", list(range(100)), invalid={40, 41, 77})
    sfm = sfm_poses(scene_from_path(folder), frame_skip=20)
    assert sfm.frames == [0, 20, 60, 80] and sfm.scheduled == 5 and sfm.invalid == 1
    for pose in (folder / "pose").iterdir():  # poses printed with 3 decimals stay valid
        matrix = np.array([[float(x) for x in line.split()] for line in pose.read_text().splitlines()])
        pose.write_text("\n".join(" ".join(f"{x:.3f}" for x in row) for row in matrix))
    assert sfm_poses(scene_from_path(folder), frame_skip=20).frames == [0, 20, 60, 80]
    assert sfm.total_frames == 100 and sfm.poses.shape == (4, 4, 4)
    np.testing.assert_allclose(sfm.poses[1][:3, 3], [0.2, 0, 1.0], atol=1e-6)


def test_sfm_poses_from_a_sparser_export(tmp_path):
    folder = _pose_folder(tmp_path, list(range(0, 150, 15)), invalid=set())
    assert sfm_poses(scene_from_path(folder), frame_skip=20).frames == [0, 30, 60, 90, 120]


def test_sfm_poses_need_a_scan(tmp_path):
    v, faces = _quad()
    write_ply(tmp_path / "bare.ply", ply_fields(v), faces)
    with pytest.raises(InputError, match="no .sens file and no pose"):
        sfm_poses(scene_from_path(tmp_path / "bare.ply"))


def test_sfm_poses_and_camera_from_a_sens_file(tmp_path):
    folder = _pose_folder(tmp_path, [], invalid=set())
    k_color = np.eye(4)
    k_color[0, 0] = k_color[1, 1] = 1170.0
    k_color[0, 2], k_color[1, 2] = 647.5, 483.5
    k_depth = np.eye(4)
    k_depth[:3, :3] = K640
    header = SensHeader(
        "test", k_color, np.eye(4), k_depth, np.eye(4), "jpeg", "zlib_ushort", 1296, 968, 640, 480, 1000.0, 45
    )
    blank_color, blank_depth = encode_color(np.zeros((4, 4, 3), np.uint8)), encode_depth(np.zeros((4, 4)))
    frames = []
    for i in range(45):
        pose = np.eye(4)
        pose[0, 3] = i
        if i == 20:
            pose[:] = -np.inf
        frames.append(SensFrame(pose, i, i, blank_color, blank_depth))
    write_sens(folder / "scene1001_00.sens", header, frames)
    scene = scene_from_path(folder)
    sfm = sfm_poses(scene, frame_skip=20)
    assert sfm.frames == [0, 40] and sfm.invalid == 1 and sfm.source.suffix == ".sens"
    np.testing.assert_allclose(sfm.poses[1][0, 3], 40.0)
    depth = scan_camera(scene)
    np.testing.assert_allclose(depth.intrinsic, K640, rtol=1e-6)
    color = scan_camera(scene, "color", 640, 480)
    np.testing.assert_allclose(color.intrinsic, scale_intrinsic(k_color, (1296, 968), (640, 480)), rtol=1e-6)
    assert depth.extrinsic is None and color.source.endswith(".sens")


def test_scan_camera_from_exported_files_and_defaults(tmp_path):
    folder = _pose_folder(tmp_path, [0], invalid=set())
    assert scan_camera(scene_from_path(folder)).source == "default"
    (folder / "intrinsic").mkdir()
    k = np.eye(4)
    k[0, 0], k[1, 1], k[0, 2], k[1, 2] = 1000.0, 1000.0, 639.5, 479.5
    (folder / "intrinsic" / "intrinsic_color.txt").write_text(format_matrix(k))
    (folder / "scene1001_00.txt").write_text("colorWidth = 1280\ncolorHeight = 960\n")
    camera = scan_camera(scene_from_path(folder), "color", 640, 480)
    np.testing.assert_allclose(camera.intrinsic, [[500.0, 0, 319.5], [0, 500.0, 239.5], [0, 0, 1]])


def test_scan_camera_from_the_authors_export_at_the_scene_root(tmp_path):
    """The authors' exporter writes intrinsic_depth.txt and extrinsic_depth.txt beside pose/ (no
    intrinsic/ folder): read, its extrinsic right-multiplied into the SfM poses, both stamped."""
    folder = _pose_folder(tmp_path, [0], invalid=set())
    k = np.diag([580.0, 580.0, 1.0, 1.0])
    k[0, 2], k[1, 2] = 320.0, 240.0
    (folder / "intrinsic_depth.txt").write_text(format_matrix(k))
    ext = np.eye(4)
    ext[:3, 3] = [0.05, 0.0, 0.0]
    (folder / "extrinsic_depth.txt").write_text(format_matrix(ext))
    scene = scene_from_path(folder)
    camera = scan_camera(scene)
    assert camera.source == str(folder / "intrinsic_depth.txt")
    np.testing.assert_allclose(camera.intrinsic, [[580.0, 0, 320.0], [0, 580.0, 240.0], [0, 0, 1]])
    pose = format_matrix(look_at(np.array([0.0, 0, 1.0]), np.array([1.0, 5, 1])))
    expected = np.array([[float(x) for x in line.split()] for line in pose.splitlines()]) @ ext
    np.testing.assert_allclose(sfm_poses(scene, camera=camera).poses[0], expected, atol=1e-6)
    stamp = render_stamp(scene, read_mesh(scene.mesh_path), RenderOptions(poses="sfm"))
    assert {"intrinsic", "extrinsic", "pose"} <= set(stamp.inputs)
    (folder / "intrinsic").mkdir()  # ScanNet's reader's folder wins over the root
    (folder / "intrinsic" / "intrinsic_depth.txt").write_text(
        format_matrix(np.diag([500.0, 500.0, 1.0, 1.0]))
    )
    assert scan_camera(scene).source == str(folder / "intrinsic" / "intrinsic_depth.txt")


# ------------------------------------------------------------------------------------------ images


def _quad():
    v = np.array([[-1, -1, 2], [1, -1, 2], [1, 1, 2], [-1, 1, 2]], dtype=np.float32)
    return v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int32)


def test_shader_smooth_flat_label_depth():
    v, faces = _quad()
    colors = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [10, 20, 30]], dtype=np.uint8)
    labels = np.array([1, 5, 7, 50])  # 50 is not a nyu40 id: unannotated
    k = np.array([[4.0, 0, 2.5], [0, 4.0, 1.4], [0, 0, 1]])
    hits = RayCaster(v, faces).cast(k, np.eye(4), 6, 4)
    images = Shader(faces, colors, labels, "smooth").shade(hits)
    # Pixel (row 0, col 3): plane point (0.25, -0.7), triangle 0, weights (0.375, 0.475, 0.15).
    np.testing.assert_allclose(images.color[0, 3], np.array([0.375, 0.475, 0.15]) * 255, atol=0.51)
    assert images.label[0, 3] == 5
    # Pixel (row 3, col 1): plane point (-0.75, 0.8), triangle 1 = (v0, v2, v3), weights (0.1, 0.125, 0.775).
    expected = 0.1 * colors[0] + 0.125 * colors[2] + 0.775 * colors[3]
    np.testing.assert_allclose(images.color[3, 1], expected, atol=0.51)  # rounded to uint8
    assert images.label[3, 1] == 0
    assert np.all(images.color[:, [0, 5]] == 0) and np.all(images.label[:, [0, 5]] == 0)
    assert np.all(images.depth[hits.hit] == 2000) and np.all(images.depth[~hits.hit] == 0)
    flat = Shader(faces, colors, None, "flat").shade(hits)
    assert flat.label is None
    np.testing.assert_array_equal(flat.color[0, 3], [85, 85, 85])  # (255 + 0 + 0) // 3 per channel
    np.testing.assert_array_equal(flat.color[3, 1], [88, 6, 95])  # [265, 20, 285] // 3


def test_shader_lights_a_colourless_mesh_from_the_camera():
    v, faces = _quad()
    k = np.array([[4.0, 0, 2.5], [0, 4.0, 1.4], [0, 0, 1]])
    rays = pinhole_rays(k, np.eye(4), 6, 4)
    hits = RayCaster(v, faces).cast_rays(rays)
    color = Shader(faces, None).shade(hits, rays[..., 3:]).color
    d = rays[0, 3, 3:]  # direction (0.125, -0.35, 1); the quad's normal is +z
    expected = 160 * (0.35 + 0.65 / np.linalg.norm(d))
    np.testing.assert_allclose(color[0, 3], [expected] * 3, atol=0.51)
    assert np.all(color[:, [0, 5]] == 0)


def test_depth_mm_rounds_and_saturates():
    np.testing.assert_array_equal(depth_mm(np.array([0.0014, 1.2346, np.inf, 70.0])), [1, 1235, 0, 65535])


# ---------------------------------------------------------------------------------------- coverage


def _brute_greedy(sets, n, max_views=None, coverage=None, revealed=None):
    covered, order, gains = set(), [], []
    while max_views is None or len(order) < max_views:
        if coverage is not None and len(covered) >= coverage * n:
            break
        best = max(range(len(sets)), key=lambda i: (len(set(sets[i]) - covered), -i))
        gain = len(set(sets[best]) - covered)
        if gain == 0:
            break
        covered |= set(sets[best]) | (set(revealed[best]) if revealed else set())
        order.append(best)
        gains.append(gain)
    return order, gains


@pytest.mark.parametrize("seed", range(4))
def test_greedy_coverage_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = 300
    sets = [np.unique(rng.integers(0, n, rng.integers(0, 80))).astype(np.int32) for _ in range(60)]
    for kwargs in ({}, {"max_views": 5}, {"coverage": 0.5}):
        order, gains = greedy_coverage(sets, n, **kwargs)
        ref_order, ref_gains = _brute_greedy(sets, n, **kwargs)
        assert order == ref_order and gains == ref_gains
        covered = np.zeros(n, bool)
        for i, g in zip(order, gains, strict=True):
            assert np.count_nonzero(~covered[sets[i]]) == g
            covered[sets[i]] = True
    # Revealed (full-size) sets also count as covered once a view is picked.
    revealed = [np.union1d(x, rng.integers(0, n, 20)).astype(np.int32) for x in sets]
    calls = []

    def reveal(i, gain):
        calls.append((i, gain))
        return revealed[i]

    order, gains = greedy_coverage(sets, n, reveal=reveal)
    assert (order, gains) == _brute_greedy(sets, n, revealed=revealed)
    assert calls == list(zip(order, gains, strict=True))
    assert greedy_coverage([], 10) == ([], [])


# ------------------------------------------------------------------------------------------- stage


def write_room(root: Path, scene_id: str = "scene1002_00", labels: bool = True, poses: bool = True) -> Path:
    """A 4 x 3 x 2.6 m room (inward faces, label wall/floor) with two boxes, stored rotated by ALIGN."""
    parts = []
    room = trimesh.creation.box(extents=(4, 3, 2.6))
    room.apply_translation((2, 1.5, 1.3))
    room.invert()
    parts.append((room.subdivide_to_size(0.15), 1, (190, 190, 180)))
    for centre, extents, label, color in (
        ((1, 1, 0.4), (1.0, 0.8, 0.8), 3, (120, 80, 40)),
        ((3, 2, 0.3), (1.2, 1.4, 0.6), 4, (30, 60, 200)),
    ):
        box = trimesh.creation.box(extents=extents)
        box.apply_translation(centre)
        parts.append((box.subdivide_to_size(0.15), label, color))
    vs, fs, cs, ls, offset = [], [], [], [], 0
    for mesh, label, color in parts:
        v = np.asarray(mesh.vertices)
        lab = np.full(len(v), label)
        if label == 1:
            lab[v[:, 2] < 1e-6] = 2
        vs.append(v), fs.append(np.asarray(mesh.faces) + offset), ls.append(lab)
        cs.append(np.tile(np.array(color, np.uint8), (len(v), 1)))
        offset += len(v)
    aligned, faces = np.concatenate(vs), np.concatenate(fs).astype(np.int32)
    stored = ((aligned - ALIGN[:3, 3]) @ ALIGN[:3, :3]).astype(np.float32)
    colors = np.concatenate(cs)
    folder = root / scene_id
    folder.mkdir(parents=True)
    fields = ply_fields(stored, colors)
    write_ply(folder / f"{scene_id}_vh_clean_2.ply", fields, faces)
    if labels:
        label_fields = {**fields, "label": np.concatenate(ls).astype(np.uint16)}
        write_ply(folder / f"{scene_id}_vh_clean_2.labels.ply", label_fields, faces)
    (folder / f"{scene_id}.txt").write_text(
        "axisAlignment = " + " ".join(f"{x:f}" for x in ALIGN.ravel()) + "\n"
    )
    if poses:
        (folder / "pose").mkdir()
        for i in range(0, 120):  # a slow turn at the room centre, looking at one wall half
            a = np.radians(i * 1.5)
            eye = np.array([2.0, 1.5, 1.5])
            pose = np.linalg.inv(ALIGN) @ look_at(eye, eye + [np.cos(a), np.sin(a), -0.3])
            if i in (20, 21, 60):
                pose[:] = -np.inf
            (folder / "pose" / f"{i}.txt").write_text(format_matrix(pose))
    return folder


SMALL = {"width": 160, "height": 120, "score_scale": 4}


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """The room rendered from synthetic and from SfM poses."""
    tmp = tmp_path_factory.mktemp("render")
    folder = write_room(tmp / "data")
    scene = scene_from_path(folder)
    out = tmp / "out"
    syn = render_scene(scene, out, RenderOptions(**SMALL))
    sfm = render_scene(scene, out, RenderOptions(poses="sfm", **{k: SMALL[k] for k in ("width", "height")}))
    return scene, out, syn, sfm


def test_synthetic_view_set_contents(rendered):
    scene, out, syn, _ = rendered
    vs = read_view_set(syn.dir)
    meta = vs.meta
    assert (vs.scene_id, vs.source, vs.width, vs.height) == (scene.id, "synthetic", 160, 120)
    assert meta["candidates"] == 2700 and 0 < meta["valid"] <= 2700
    assert meta["selected"] == len(vs.names) > 3 and meta["label_images"] and meta["labels"] == "labels.ply"
    np.testing.assert_allclose(vs.intrinsic, scale_intrinsic(K640, (640, 480), (160, 120)))
    assert vs.names == [f"{i:06d}" for i in range(len(vs.names))]
    # Greedy order: scored gains never increase; full-size coverage is a running total.
    scored = [v["scored_new_vertices"] for v in meta["views"]]
    assert scored == sorted(scored, reverse=True) and scored[-1] > 0
    counts = np.array([v["new_vertices"] for v in meta["views"]])
    np.testing.assert_allclose(
        [v["coverage"] for v in meta["views"]], np.cumsum(counts) / meta["num_vertices"]
    )
    # Bottoms of the boxes and the floor under them are never visible; everything else mostly is.
    assert 0.75 < meta["coverage"] < 1.0
    for name in vs.names:
        for p in (vs.color_path(name), vs.label_path(name), vs.depth_path(name)):
            assert p.is_file()
    assert not list(syn.dir.rglob("*.tmp*")) and not (syn.dir / "started.json").exists()


def test_label_images_agree_with_labels_ply(rendered):
    """Independent check: back-project each depth pixel, take the nearest vertex's label."""
    scene, out, syn, _ = rendered
    vs = read_view_set(syn.dir)
    mesh = scene.read_mesh()
    gt = scene.ground_truth()
    tree = cKDTree(mesh.vertices)
    agree = total = 0
    k_inv = np.linalg.inv(vs.intrinsic)
    for name in vs.names:
        depth = cv2.imread(str(vs.depth_path(name)), cv2.IMREAD_UNCHANGED).astype(np.float64) / 1000
        label = cv2.imread(str(vs.label_path(name)), cv2.IMREAD_UNCHANGED)
        assert depth.shape == label.shape == (120, 160)
        assert np.all((label == 0) == (depth == 0))  # the room is closed: labels everywhere there is depth
        ii, jj = np.nonzero(depth > 0)
        cam = np.stack([jj, ii, np.ones_like(ii)], 1) @ k_inv.T * depth[ii, jj][:, None]
        pose = vs.pose(name)
        world = cam @ pose[:3, :3].T + pose[:3, 3]
        dist, nearest = tree.query(world)
        assert np.median(dist) < 0.06
        agree += int((gt[nearest] == label[ii, jj]).sum())
        total += len(ii)
    assert agree / total >= 0.99


def test_sfm_views_use_the_trajectory(rendered):
    scene, out, syn, sfm = rendered
    vs = read_view_set(sfm.dir)
    meta = vs.meta
    frames = [v["frame"] for v in meta["views"]]
    assert frames == [0, 40, 80, 100]  # every 20th of 0..119, without the -inf poses of frames 20, 60
    assert meta["candidates"] == 6 and meta["invalid"] == {"pose": 2}
    np.testing.assert_allclose(vs.pose("000001"), np.loadtxt(scene.folder / "pose" / "40.txt"), atol=1e-6)
    assert meta["coverage"] < read_view_set(syn.dir).meta["coverage"]


def test_rerun_skips_and_force_redoes(tmp_path):
    scene = scene_from_path(write_room(tmp_path / "data", poses=False))
    options = RenderOptions(max_views=4, **SMALL)
    out = tmp_path / "out"
    first = render_scene(scene, out, options)
    color = first.dir / "color" / "000000.jpg"
    stamp = color.stat().st_mtime_ns
    again = render_scene(scene, out, options)
    assert not first.skipped and again.skipped and color.stat().st_mtime_ns == stamp
    # Other settings render again; fewer views remove the stale files.
    fewer = render_scene(scene, out, RenderOptions(max_views=2, **SMALL))
    assert not fewer.skipped and fewer.stats["views"] == 2
    assert sorted(p.name for p in (first.dir / "color").iterdir()) == ["000000.jpg", "000001.jpg"]
    forced = render_scene(scene, out, RenderOptions(max_views=2, **SMALL), force=True)
    assert not forced.skipped and color.stat().st_mtime_ns != stamp
    # A touched but unchanged mesh is the same input (content hash); a changed one renders again.
    scene.mesh_path.touch()
    assert render_scene(scene, out, RenderOptions(max_views=2, **SMALL)).skipped
    mesh = read_mesh(scene.mesh_path)
    v = mesh.vertices + np.float32(0.001)
    write_ply(scene.mesh_path, ply_fields(v), mesh.faces)
    assert not render_scene(scene, out, RenderOptions(max_views=2, **SMALL)).skipped


def test_interrupted_render_resumes(tmp_path, monkeypatch):
    scene = scene_from_path(write_room(tmp_path / "data", poses=False))
    options = RenderOptions(max_views=4, **SMALL)
    real = views_module.write_view
    calls = []

    def failing(directory, name, *args, **kwargs):
        if len(calls) == 2:
            raise KeyboardInterrupt
        calls.append(name)
        real(directory, name, *args, **kwargs)

    import jpseg.stages.render as stage

    monkeypatch.setattr(stage, "write_view", failing)
    with pytest.raises(KeyboardInterrupt):
        render_scene(scene, tmp_path / "out", options)
    out = tmp_path / "out" / scene.id / "views" / "synthetic"
    assert (out / "started.json").is_file() and not (out / "views.json").exists()
    with pytest.raises(InputError, match="not a finished view set"):
        read_view_set(out)
    done = {p: p.stat().st_mtime_ns for p in (out / "color").iterdir()}
    assert len(done) == 2
    monkeypatch.setattr(stage, "write_view", real)
    result = render_scene(scene, tmp_path / "out", options)
    assert result.stats["views"] == 4 and len(read_view_set(out).names) == 4
    assert all(p.stat().st_mtime_ns == t for p, t in done.items())  # finished views were kept


def test_bare_mesh_gets_no_label_images(tmp_path):
    folder = write_room(tmp_path / "data", labels=False, poses=False)
    result = render_scene(
        scene_from_path(folder / "scene1002_00_vh_clean_2.ply"),
        tmp_path / "out",
        RenderOptions(max_views=2, **SMALL),
    )
    vs = read_view_set(result.dir)
    assert not vs.has_labels and vs.meta["labels"].startswith("none")
    assert not (result.dir / "label").exists()
    with pytest.raises(InputError, match="no label images"):
        vs.label_path(vs.names[0])


def test_point_cloud_and_bad_view_sets_are_input_errors(tmp_path):
    v, _ = _quad()
    write_ply(tmp_path / "cloud.ply", ply_fields(v), None)
    with pytest.raises(InputError, match="no faces"):
        render_scene(scene_from_path(tmp_path / "cloud.ply"), tmp_path / "out")
    (tmp_path / "vs").mkdir()
    (tmp_path / "vs" / "views.json").write_text("{not json")
    with pytest.raises(InputError, match="invalid JSON"):
        read_view_set(tmp_path / "vs")
    (tmp_path / "vs" / "views.json").write_text(json.dumps({"format": 1}))
    with pytest.raises(InputError, match="missing keys"):
        read_view_set(tmp_path / "vs")


def test_cli_render_and_errors(tmp_path):
    folder = write_room(tmp_path / "data", poses=False)
    runner = CliRunner()
    args = [
        "render",
        str(folder),
        "--out",
        str(tmp_path / "out"),
        "--view-size",
        "160x120",
        "--max-views",
        "2",
        "--json",
    ]
    result = runner.invoke(cli, args)
    assert result.exit_code == 0, result.output
    summary = json.loads(result.stdout)
    assert summary[0]["views"] == 2 and summary[0]["candidates"] == 2700 and not summary[0]["skipped"]
    assert json.loads(runner.invoke(cli, args).stdout)[0]["skipped"]
    views = views_module.read_view_set(Path(summary[0]["dir"]))
    assert (views.width, views.height) == (160, 120)
    assert cv2.imread(str(views.color_path(views.names[0]))).shape == (120, 160, 3)
    assert runner.invoke(cli, ["render", str(folder), "--view-size", "160"]).exit_code == 2
    bad = runner.invoke(cli, ["render", str(folder), "--poses", "sfm", "--out", str(tmp_path / "out")])
    assert bad.exit_code == 1 and "no .sens file and no pose/ folder" in bad.output
    assert bad.output.count("\n") == 1
    assert runner.invoke(cli, ["render", str(folder), "--coverage", "1.5"]).exit_code == 2


# ------------------------------------------------------------------------------------------ preview


def test_preview_looks_into_the_room_through_its_near_walls(tmp_path):
    folder = write_room(tmp_path / "data", poses=False)
    mesh = scene_from_path(folder).read_mesh()
    colors = np.zeros((mesh.num_vertices, 3), np.uint8)
    labels = read_mesh(folder / "scene1002_00_vh_clean_2.labels.ply").labels
    colors[labels == 4] = (0, 0, 255)  # the bed box: pure blue
    colors[labels == 1] = (255, 0, 0)  # walls red, floor (2) and cabinet (3) black
    image = render_preview(mesh.vertices, mesh.faces, colors, 320, 240)
    assert image.shape == (240, 320, 3) and image.dtype == np.uint8
    white = (image == 255).all(axis=2)
    blue = (image[..., 2] > 100) & (image[..., :2] < 30).all(axis=2)
    assert 0.1 < white.mean() < 0.8  # the room fills much of the frame, with background around
    assert blue.sum() > 200  # the bed is seen: near walls and ceiling do not hide it
    # Without peeling and cutting, the outside of the closed room hides everything inside.
    k, pose = preview_camera(mesh.vertices, 320, 240)
    closed = RayCaster(mesh.vertices, mesh.faces).cast(k, pose, 320, 240)
    inside = np.isin(closed.triangle, np.flatnonzero(labels[mesh.faces].min(axis=1) == 4))
    assert inside.sum() == 0
    result = CliRunner().invoke(
        cli,
        [
            "colorize",
            str(folder / "scene1002_00_vh_clean_2.labels.ply"),
            "--preview",
            str(tmp_path / "p.png"),
        ],
    )
    assert result.exit_code == 0, result.output
    written = cv2.imread(str(tmp_path / "p.png"))[..., ::-1]
    present = np.unique(labels)
    rows = -(-len(present) // (1280 // 240))  # the legend: one swatch per class present, 5 a row
    assert written.shape == (960 + rows * 34 + 8, 1280, 3)
    strip = written[960:]
    for k, colour in enumerate(palette_colors(present)):  # each swatch in its class's colour
        x, y = (k % 5) * 256 + 12, (k // 5) * 34 + 8
        np.testing.assert_array_equal(strip[y + 12, x + 12], colour)


def test_preview_fills_the_frame_with_the_room_not_its_bounding_box(tmp_path):
    """The room spans nearly the whole width or height of the frame, also with a fragment of debris
    floating 2 m off it (which the bounding box would have made room for)."""
    folder = write_room(tmp_path / "data", poses=False)
    mesh = scene_from_path(folder).read_mesh()
    far = mesh.vertices.max(axis=0) + np.array([2.0, 2.0, -1.0])  # a fragment 2 m off the room
    n = len(mesh.vertices)
    vertices = np.concatenate([mesh.vertices, far + np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.05, 0]])])
    faces = np.concatenate([mesh.faces, [[n, n + 1, n + 2]]])
    colors = np.full((n + 3, 3), 200, np.uint8)
    colors[n:] = (255, 0, 0)
    for v, f, c in ((mesh.vertices, mesh.faces, colors[:n]), (vertices, faces, colors)):
        image = render_preview(v, f, c, 320, 240)
        room = ~(image == 255).all(axis=2) & ~((image[..., 0] > 200) & (image[..., 1] < 60))
        ink = np.argwhere(room)
        (y0, x0), (y1, x1) = ink.min(axis=0), ink.max(axis=0)
        assert (x1 - x0) / 320 > 0.9 or (y1 - y0) / 240 > 0.9


def test_rerun_through_another_spelling_of_the_path_is_skipped(tmp_path):
    from helpers import write_scannet_scene

    labels = np.array([1] * 40 + [2] * 41)
    write_scannet_scene(tmp_path / "data", "scene0000_00", labels)
    options = RenderOptions(width=32, height=24, max_views=2)
    first = render_scene(scene_from_path("data/scene0000_00"), tmp_path / "out", options)
    again = render_scene(scene_from_path(tmp_path / "data" / "scene0000_00"), tmp_path / "out", options)
    assert not first.skipped and again.skipped


def test_candidate_filter_counts_a_ray_that_hits_nothing_as_depth_zero():
    """The paper's "insufficient context" rule: more than half of the pixels must hit at over 0.5 m.
    A camera 2 m from a 2 x 2 m quad with a 90° field of view sees it in the middle quarter of the
    image only: 1/4 of its pixels are deep, the misses count as depth 0, so it is invalid."""
    from jpseg.render.coverage import score_candidates

    v, faces = _quad()
    faces = faces[:, ::-1].copy()  # facing the cameras
    k = np.array([[8.0, 0, 7.5], [0, 8.0, 7.5], [0, 0, 1]])  # 16 x 16 pixels, 90° field of view
    near = np.eye(4)
    near[2, 3] = 1.0  # 1 m from the quad: it fills the whole view
    scores = score_candidates(RayCaster(v, faces), k, np.stack([np.eye(4), near]), 16, 16, scale=1)
    np.testing.assert_allclose(scores.depth_fraction, [0.25, 1.0])
    assert scores.valid.tolist() == [False, True] and scores.invalid_depth == 1


def test_a_resumed_render_never_keeps_views_of_an_earlier_render(tmp_path, monkeypatch):
    """Finished 32x24 SfM views, then a 48x36 render interrupted after one view: the resumed
    48x36 render must not take the old 32x24 files (same poses, same names) for its own."""
    import cv2

    import jpseg.stages.render as stage

    scene = scene_from_path(write_room(tmp_path / "data"))
    out = tmp_path / "out"
    render_scene(scene, out, RenderOptions(poses="sfm", width=32, height=24))
    real, calls = views_module.write_view, []

    def failing(directory, name, *args, **kwargs):
        if calls:
            raise KeyboardInterrupt
        calls.append(name)
        real(directory, name, *args, **kwargs)

    monkeypatch.setattr(stage, "write_view", failing)
    with pytest.raises(KeyboardInterrupt):
        render_scene(scene, out, RenderOptions(poses="sfm", width=48, height=36))
    monkeypatch.setattr(stage, "write_view", real)
    result = render_scene(scene, out, RenderOptions(poses="sfm", width=48, height=36))
    shapes = {cv2.imread(str(p)).shape[:2] for p in (result.dir / "color").iterdir()}
    assert shapes == {(36, 48)} and len(list((result.dir / "color").iterdir())) == result.stats["views"]


def test_a_pose_file_rewritten_in_place_renders_the_sfm_views_again(tmp_path):
    scene = scene_from_path(write_room(tmp_path / "data"))
    options = RenderOptions(poses="sfm", width=32, height=24)
    assert not render_scene(scene, tmp_path / "out", options).skipped
    assert render_scene(scene, tmp_path / "out", options).skipped
    pose = scene.folder / "pose" / "0.txt"
    m = np.loadtxt(pose)
    m[0, 3] += 0.5
    np.savetxt(pose, m)  # same folder, same file count: only this file's size/mtime tell
    assert not render_scene(scene, tmp_path / "out", options).skipped
