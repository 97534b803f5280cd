"""The render stage: one scene's view set from SfM or synthetic poses.

Synthetic candidates are scored at reduced resolution; the greedy coverage then renders each view
it picks at full size right away, and the vertices that full-size view sees count as covered.
``started.json`` (the stamp of the render under way) is written before the first image, then
``views.json`` and ``stamp.json`` last, so an interrupted run resumes, keeping the views already
written; a rerun whose stamp matches does nothing unless ``force``, and any other redoes the views,
saying why.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from jpseg.errors import InputError
from jpseg.io.atomic import write_json
from jpseg.io.layout import STARTED_JSON, VIEWS_JSON, views_dir
from jpseg.io.mesh import Mesh
from jpseg.io.scannet import AGGREGATION_SUFFIX, LABELS_SUFFIX, SEGS_SUFFIX, SceneRef, format_matrix
from jpseg.io.stamp import STAMP_FILE, Stamp, file_record, mesh_counts, read_stamp, sidecar_records
from jpseg.progress import NULL, Reporter
from jpseg.render.cameras import (
    Camera,
    exported_intrinsics,
    scan_camera,
    sfm_poses,
    stored_pose,
    synthetic_poses,
)
from jpseg.render.coverage import VertexMarker, greedy_coverage, score_candidates
from jpseg.render.images import Shader
from jpseg.render.options import RenderOptions
from jpseg.render.raycast import RayCaster, pinhole_rays
from jpseg.render.views import FORMAT_VERSION, remove_stale, view_complete, view_file, write_view
from jpseg.stages.common import SceneResults, StageResult, for_each_scene, reusable
from jpseg.stages.options import Scenes


def render_stamp(scene: SceneRef, mesh: Mesh, options: RenderOptions) -> Stamp:
    """What a view set of ``scene`` rendered with ``options`` is made from."""
    inputs = {"mesh": file_record(scene.mesh_path)}
    inputs.update(sidecar_records(mesh))
    if scene.folder is not None:
        for suffix in (LABELS_SUFFIX, SEGS_SUFFIX, AGGREGATION_SUFFIX, ".txt", ".sens"):
            path = scene.folder / f"{scene.id}{suffix}"
            if path.is_file():
                inputs[suffix.lstrip(".")] = file_record(path)
        exported = exported_intrinsics(scene, options.intrinsics)
        if exported is not None:
            inputs["intrinsic"] = file_record(exported[0])
            if exported[1].is_file():
                inputs["extrinsic"] = file_record(exported[1])
        if options.poses == "sfm" and (scene.folder / "pose").is_dir():
            inputs["pose"] = file_record(scene.folder / "pose")
    return Stamp("render", FORMAT_VERSION, inputs, mesh_counts(mesh), options.stamp_settings())


def _labels(scene: SceneRef, mesh: Mesh) -> tuple[np.ndarray | None, str | None]:
    """Per-vertex nyu40 ground truth and where it came from, or (None, None)."""
    if (gt_file := scene.ground_truth_file()) is not None:
        labels = scene.ground_truth()
        source = "aggregation" if gt_file.name.endswith(SEGS_SUFFIX) else "labels.ply"
    elif mesh.labels is not None:
        labels, source = mesh.labels, "mesh"
    else:
        return None, None
    if len(labels) != mesh.num_vertices:
        where = scene.folder or scene.mesh_path
        raise InputError(f"ground truth has {len(labels)} labels for {mesh.num_vertices} vertices", where)
    return labels, source


class _ViewRenderer:
    """Renders views at full size one after the other: names them by rank, writes their files
    and keeps the running vertex coverage."""

    def __init__(
        self, out: Path, caster: RayCaster, camera: Camera, shader: Shader, resume: bool, quality: int
    ):
        self.out, self.caster, self.camera, self.shader = out, caster, camera, shader
        self.resume, self.quality = resume, quality
        self.with_labels = shader.corner_labels is not None
        self.marker = VertexMarker(caster.faces, len(caster.vertices))
        self.covered = np.zeros(len(caster.vertices), dtype=bool)
        self.views: list[dict[str, Any]] = []
        self.total = 0

    @property
    def coverage(self) -> float:
        return self.total / len(self.covered)

    def render(self, pose: np.ndarray, record: dict[str, Any]) -> np.ndarray:
        """Render and write the next view; returns the vertices it sees."""
        name = f"{len(self.views):06d}"
        rays = pinhole_rays(self.camera.intrinsic, pose, self.camera.width, self.camera.height)
        hits = self.caster.cast_rays(rays)
        seen = self.marker.seen(hits)
        new = int(np.count_nonzero(~self.covered[seen]))
        self.covered[seen] = True
        self.total += new
        if not (self.resume and self._written(name, pose)):
            write_view(self.out, name, pose, self.shader.shade(hits, rays[..., 3:]), self.quality)
        self.views.append({"name": name, **record, "new_vertices": new, "coverage": self.coverage})
        return seen

    def _written(self, name: str, pose: np.ndarray) -> bool:
        """Whether an interrupted run of the same settings already wrote this view."""
        if not view_complete(self.out, name, self.with_labels):
            return False
        return view_file(self.out, "pose", name).read_text() == format_matrix(pose)


def _render_sfm(
    scene: SceneRef, options: RenderOptions, camera: Camera, renderer: _ViewRenderer, reporter: Reporter
) -> dict[str, Any]:
    sfm = sfm_poses(scene, options.frame_skip, camera)
    with reporter.task(
        f"{scene.id}: rendering {len(sfm.frames)} SfM views", total=len(sfm.frames)
    ) as advance:
        for frame, pose in zip(sfm.frames, sfm.poses, strict=True):
            renderer.render(stored_pose(pose), {"frame": int(frame)})
            advance(1, coverage=renderer.coverage)
    return {
        "pose_source": str(sfm.source),
        "frames": sfm.total_frames,
        "candidates": sfm.scheduled,
        "valid": len(sfm.frames),
        "invalid": {"pose": sfm.invalid},
    }


def _render_synthetic(
    scene: SceneRef,
    mesh: Mesh,
    caster: RayCaster,
    camera: Camera,
    options: RenderOptions,
    renderer: _ViewRenderer,
    reporter: Reporter,
) -> dict[str, Any]:
    alignment = scene.axis_alignment()
    candidates = synthetic_poses(mesh.vertices, alignment)
    poses = np.array([stored_pose(p) for p in candidates.poses])
    with reporter.task(f"{scene.id}: scoring {len(poses)} candidate views", total=len(poses)) as advance:
        scores = score_candidates(
            caster, camera.intrinsic, poses, camera.width, camera.height, options.score_scale, advance=advance
        )
    num_valid = int(scores.valid.sum())
    if num_valid == 0:
        reporter.warn(f"{scene.id}: no synthetic candidate view is valid; the view set is empty")
    elif scores.invalid_back_faces > (len(poses) - scores.invalid_depth) / 2:
        reporter.warn(
            f"{scene.id}: most candidate views see mostly back faces; are the mesh's face normals flipped?"
        )

    with reporter.task(f"{scene.id}: choosing and rendering views") as advance:

        def reveal(i: int, gain: int) -> np.ndarray:
            h, ix, iy, att, az = candidates.params[i]
            record = {
                "candidate": i,
                "height": h,
                "cell": [int(ix), int(iy)],
                "attitude": att,
                "azimuth": az,
                "scored_new_vertices": gain,
            }
            seen = renderer.render(poses[i], record)
            advance(1, coverage=renderer.coverage)
            return seen

        greedy_coverage(scores.seen, mesh.num_vertices, options.max_views, options.coverage, reveal)
    return {
        "alignment": None if alignment is None else alignment.tolist(),
        "candidates": len(poses),
        "valid": num_valid,
        "invalid": {"depth": scores.invalid_depth, "back_faces": scores.invalid_back_faces},
        "score_size": [
            max(1, camera.width // options.score_scale),
            max(1, camera.height // options.score_scale),
        ],
    }


def run_scenes(
    scenes: Scenes, options: RenderOptions = RenderOptions(), reporter: Reporter = NULL
) -> SceneResults:
    """Render the view set of each selected scene."""
    options.check()
    return for_each_scene(
        scenes, lambda scene, root, force: run(scene, root, options, force, reporter), reporter
    )


def run(
    scene: SceneRef,
    root: Path,
    options: RenderOptions = RenderOptions(),
    force: bool = False,
    reporter: Reporter = NULL,
) -> StageResult:
    """Render one scene's view set into ``views_dir(root, scene.id, options.poses)``; reuse a
    finished one only when its stamp matches."""
    options.check()
    start = time.perf_counter()
    out = views_dir(Path(root), scene.id, options.poses)
    mesh = scene.read_mesh()
    if mesh.is_point_cloud:
        raise InputError("has no faces: rendering needs a triangle mesh", scene.mesh_path)
    stamp = render_stamp(scene, mesh, options)
    done = read_stamp(out)
    meta = _read_meta(out) if done is not None else None
    complete = meta is not None and all(
        view_complete(out, v["name"], meta["label_images"]) for v in meta["views"]
    )
    reuse, redone = reusable(
        stamp, done, force, f"{scene.id}: {options.poses} views", "rendering again", reporter, complete
    )
    if reuse:
        return StageResult(scene.id, out, True, _stats(meta, time.perf_counter() - start))

    labels, label_source = _labels(scene, mesh)
    caster = RayCaster(mesh.vertices, mesh.faces, options.threads)
    camera = scan_camera(scene, options.intrinsics, options.width, options.height)
    resume = not force and stamp.mismatch(read_stamp(out, STARTED_JSON)) is None
    for stale in (STAMP_FILE, VIEWS_JSON):
        (out / stale).unlink(missing_ok=True)
    if not resume:  # files left from another render must never pass for this one's on a later resume
        remove_stale(out, [], True)
    stamp.write(out, STARTED_JSON)
    shader = Shader(mesh.faces, mesh.colors, labels, options.shading, mesh.texture)
    if mesh.texture is not None:
        h, w = mesh.texture.image.shape[:2]
        reporter.info(f"{scene.id}: views coloured from its {w}x{h} texture")
    renderer = _ViewRenderer(out, caster, camera, shader, resume, options.jpeg_quality)
    if options.poses == "sfm":
        info = _render_sfm(scene, options, camera, renderer, reporter)
    else:
        info = _render_synthetic(scene, mesh, caster, camera, options, renderer, reporter)
    remove_stale(out, [v["name"] for v in renderer.views], labels is not None)

    meta = {
        "format": FORMAT_VERSION,
        "scene_id": scene.id,
        "source": options.poses,
        "mesh": str(scene.mesh_path),
        "num_vertices": mesh.num_vertices,
        "num_faces": int(len(mesh.faces)),
        "width": camera.width,
        "height": camera.height,
        "intrinsic": camera.intrinsic.tolist(),
        "intrinsic_source": camera.source,
        "label_images": labels is not None,
        "labels": label_source or "none: the scene has no ground truth, so no label images",
        **info,
        "selected": len(renderer.views),
        "coverage": renderer.coverage,
        "views": renderer.views,
    }
    write_json(out / VIEWS_JSON, meta)
    stamp.write(out)
    (out / STARTED_JSON).unlink(missing_ok=True)
    return StageResult(scene.id, out, False, _stats(meta, time.perf_counter() - start), redone)


def _read_meta(out: Path) -> dict[str, Any] | None:
    try:
        return json.loads((out / VIEWS_JSON).read_text("utf-8"))
    except (OSError, ValueError):
        return None


def _stats(meta: dict[str, Any], seconds: float) -> dict[str, Any]:
    return {
        "source": meta["source"],
        "candidates": meta["candidates"],
        "valid": meta["valid"],
        "views": meta["selected"],
        "coverage": meta["coverage"],
        "label_images": meta["label_images"],
        "seconds": round(seconds, 3),
    }
