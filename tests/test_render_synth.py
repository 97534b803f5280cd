"""The render stage on a generated (jpseg synth) scene: the acceptance checks of issue 4."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from jpseg.io.mesh import read_mesh
from jpseg.io.scannet import LABELS_SUFFIX, read_exported_poses, scene_from_path
from jpseg.render.options import RenderOptions
from jpseg.render.raycast import RayCaster
from jpseg.render.views import read_view_set
from jpseg.stages.render import run as render_scene
from jpseg.synth.dataset import SynthSettings, generate_dataset


@pytest.fixture(scope="module")
def synth_render(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("synth")
    generate_dataset(tmp / "data", SynthSettings(scenes=1, seed=3, spacing=0.08))
    scene = scene_from_path(tmp / "data" / "scans" / "scene1000_00")
    size = {"width": 160, "height": 120}
    syn = render_scene(scene, tmp / "out", RenderOptions(score_scale=4, **size))
    sfm = render_scene(scene, tmp / "out", RenderOptions(poses="sfm", **size))
    return scene, read_view_set(syn.dir), read_view_set(sfm.dir)


def test_synthetic_candidates_and_selection(synth_render):
    scene, syn, _ = synth_render
    meta = syn.meta
    assert meta["candidates"] == 2700 and meta["valid"] > 500 and meta["labels"] == "aggregation"
    assert meta["alignment"] is not None  # poses were placed in the axis-aligned frame
    assert len(syn.names) == meta["selected"] > 10 and meta["coverage"] > 0.7


def test_label_images_agree_with_labels_ply_through_the_hits(synth_render):
    """Independent of the renderer's max-weight rule: back-project each depth pixel, and take the
    labels.ply label of the hit face's corner nearest to that point."""
    scene, syn, _ = synth_render
    labelled = read_mesh(scene.file(LABELS_SUFFIX))
    caster = RayCaster(labelled.vertices, labelled.faces)
    k_inv = np.linalg.inv(syn.intrinsic)
    agree = total = 0
    for name in syn.names[:: max(1, len(syn.names) // 12)]:
        depth = cv2.imread(str(syn.depth_path(name)), cv2.IMREAD_UNCHANGED).astype(np.float64) / 1000
        label = cv2.imread(str(syn.label_path(name)), cv2.IMREAD_UNCHANGED)
        pose = syn.pose(name)
        hits = caster.cast(syn.intrinsic, pose, syn.width, syn.height)
        assert np.array_equal(hits.hit, depth > 0)
        ii, jj = np.nonzero(hits.hit)
        cam = np.stack([jj, ii, np.ones_like(ii)], 1) @ k_inv.T * depth[ii, jj][:, None]
        world = cam @ pose[:3, :3].T + pose[:3, 3]
        corners = labelled.faces[hits.triangle[ii, jj]]
        dist = np.linalg.norm(labelled.vertices[corners] - world[:, None, :], axis=2)
        nearest = corners[np.arange(len(ii)), dist.argmin(axis=1)]
        agree += int((labelled.labels[nearest] == label[ii, jj]).sum())
        total += len(ii)
    assert total > 10_000 and agree / total >= 0.99


def test_sfm_views_follow_the_trajectory_and_see_less(synth_render):
    scene, syn, sfm = synth_render
    poses = read_exported_poses(scene.folder / "pose")
    scheduled = [f for f, _ in poses if f % 20 == 0]
    valid = [f for f, p in poses if f % 20 == 0 and np.isfinite(p).all()]
    frames = [v["frame"] for v in sfm.meta["views"]]
    assert frames == valid and sfm.meta["candidates"] == len(scheduled)
    assert sfm.meta["invalid"]["pose"] == len(scheduled) - len(valid)
    assert sfm.meta["coverage"] < syn.meta["coverage"]
