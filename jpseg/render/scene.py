"""The render stage: one scene's view set from SfM or synthetic poses.

Synthetic views are chosen by greedy coverage over candidates scored at reduced resolution; only
the chosen views are rendered at full size. The plan (poses, scores) is saved before rendering so
that an interrupted run resumes with the views it has not written yet; ``views.json`` is written
last. A rerun with the same inputs and settings does nothing unless ``force``.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from jpseg.errors import InputError
from jpseg.io.atomic import write_json
from jpseg.io.layout import POSE_SOURCES, views_dir
from jpseg.io.mesh import Mesh
from jpseg.io.scannet import AGGREGATION_SUFFIX, LABELS_SUFFIX, SEGS_SUFFIX, SceneRef
from jpseg.progress import NULL, Reporter
from jpseg.render.cameras import HEIGHT, WIDTH, Camera, scan_camera, sfm_poses, stored_pose, synthetic_poses
from jpseg.render.coverage import VertexMarker, greedy_coverage, score_candidates
from jpseg.render.images import SHADINGS, Shader
from jpseg.render.raycast import RayCaster, pinhole_rays
from jpseg.render.views import (
    FORMAT_VERSION,
    VIEWS_JSON,
    remove_stale,
    view_complete,
    write_view,
)

PLAN_JSON = "plan.json"


@dataclass(frozen=True)
class RenderOptions:
    """Settings of one render; every field is recorded in ``views.json``."""

    poses: str = "synthetic"
    width: int = WIDTH
    height: int = HEIGHT
    intrinsics: str = "depth"
    frame_skip: int = 20
    shading: str = "smooth"
    max_views: int | None = None
    coverage: float | None = None
    score_scale: int = 4
    jpeg_quality: int = 95

    def check(self) -> None:
        """Raise InputError for settings that cannot work."""
        if self.poses not in POSE_SOURCES:
            raise InputError(f"unknown pose source {self.poses!r} (choose from {', '.join(POSE_SOURCES)})")
        if self.intrinsics not in ("depth", "color"):
            raise InputError(f"intrinsics must be 'depth' or 'color', got {self.intrinsics!r}")
        if self.shading not in SHADINGS:
            raise InputError(f"shading must be one of {', '.join(SHADINGS)}, got {self.shading!r}")
        if self.width < 8 or self.height < 8:
            raise InputError(f"image size {self.width}x{self.height} is too small")
        if self.frame_skip < 1 or self.score_scale < 1 or self.max_views is not None and self.max_views < 1:
            raise InputError("--frame-skip, --score-scale and --max-views must be at least 1")
        if self.coverage is not None and not 0 < self.coverage <= 1:
            raise InputError(f"--coverage must be in (0, 1], got {self.coverage}")
        if self.poses == "sfm" and (self.max_views is not None or self.coverage is not None):
            raise InputError(
                "--max-views and --coverage select synthetic views; SfM renders every frame kept"
            )
        if not 1 <= self.jpeg_quality <= 100:
            raise InputError(f"JPEG quality must be 1..100, got {self.jpeg_quality}")


@dataclass
class RenderResult:
    """What one scene's render did, for summaries and ``--json``."""

    scene_id: str
    dir: Path
    skipped: bool
    stats: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> dict[str, Any]:
        return {"scene_id": self.scene_id, "dir": str(self.dir), "skipped": self.skipped, **self.stats}


def _fingerprint(paths: list[Path]) -> dict[str, list[int]]:
    """Size and modification time of each input that exists (a folder: its file count)."""
    out = {}
    for p in paths:
        if p.is_file():
            st = p.stat()
            out[str(p)] = [st.st_size, st.st_mtime_ns]
        elif p.is_dir():
            out[str(p)] = [sum(1 for _ in p.iterdir()), p.stat().st_mtime_ns]
    return out


def _inputs(scene: SceneRef, options: RenderOptions) -> dict[str, list[int]]:
    paths = [scene.mesh_path]
    if scene.folder is not None:
        names = [f"{scene.id}{s}" for s in (LABELS_SUFFIX, SEGS_SUFFIX, AGGREGATION_SUFFIX, ".txt", ".sens")]
        paths += [scene.folder / n for n in names]
        paths += [
            scene.folder / "intrinsic" / f"{k}_{options.intrinsics}.txt" for k in ("intrinsic", "extrinsic")
        ]
        if options.poses == "sfm":
            paths.append(scene.folder / "pose")
    return _fingerprint(paths)


def _labels(scene: SceneRef, mesh: Mesh) -> tuple[np.ndarray | None, str | None]:
    """Per-vertex nyu40 ground truth and where it came from, or (None, None)."""
    if scene.has_ground_truth():
        labels = scene.ground_truth()
        source = "aggregation" if scene.file(SEGS_SUFFIX) and scene.file(AGGREGATION_SUFFIX) else "labels.ply"
    elif mesh.labels is not None:
        labels, source = mesh.labels, "mesh"
    else:
        return None, None
    if len(labels) != mesh.num_vertices:
        where = scene.folder or scene.mesh_path
        raise InputError(f"ground truth has {len(labels)} labels for {mesh.num_vertices} vertices", where)
    return labels, source


def _matches(path: Path, settings: dict, inputs: dict) -> dict | None:
    """The JSON at ``path`` if it records the same settings and inputs, else None."""
    try:
        meta = json.loads(path.read_text("utf-8"))
    except (OSError, ValueError):
        return None
    if (
        meta.get("format") != FORMAT_VERSION
        or meta.get("settings") != settings
        or meta.get("inputs") != inputs
    ):
        return None
    return meta


def _sfm_plan(scene: SceneRef, options: RenderOptions, camera: Camera) -> dict[str, Any]:
    sfm = sfm_poses(scene, options.frame_skip, camera)
    views = [
        {"name": f"{i:06d}", "frame": int(f), "pose": stored_pose(p).tolist()}
        for i, (f, p) in enumerate(zip(sfm.frames, sfm.poses, strict=True))
    ]
    return {"pose_source": str(sfm.source), "frames": sfm.total_frames, "candidates": sfm.scheduled,
            "valid": len(views), "invalid": {"pose": sfm.invalid}, "views": views}  # fmt: skip


def _synthetic_plan(scene: SceneRef, mesh: Mesh, caster: RayCaster, camera: Camera, options: RenderOptions,
                    reporter: Reporter) -> dict[str, Any]:  # fmt: skip
    alignment = scene.axis_alignment()
    candidates = synthetic_poses(mesh.vertices, alignment)
    poses = np.array([stored_pose(p) for p in candidates.poses])
    with reporter.task(f"{scene.id}: scoring {len(poses)} candidate views", total=len(poses)) as advance:
        scores = score_candidates(caster, camera.intrinsic, poses, camera.width, camera.height,
                                  options.score_scale, advance=advance)  # fmt: skip
    order, gains = greedy_coverage(scores.seen, mesh.num_vertices, options.max_views, options.coverage)
    num_valid = int(scores.valid.sum())
    if num_valid == 0:
        reporter.warn(f"{scene.id}: no synthetic candidate view is valid; the view set is empty")
    elif scores.invalid_back_faces > (len(poses) - scores.invalid_depth) / 2:
        reporter.warn(
            f"{scene.id}: most candidate views see mostly back faces; are the mesh's face normals flipped?"
        )
    views = []
    for rank, (i, gain) in enumerate(zip(order, gains, strict=True)):
        h, ix, iy, att, az = candidates.params[i]
        views.append({"name": f"{rank:06d}", "candidate": i, "height": h, "cell": [int(ix), int(iy)],
                      "attitude": att, "azimuth": az, "scored_new_vertices": gain,
                      "pose": poses[i].tolist()})  # fmt: skip
    return {
        "alignment": None if alignment is None else alignment.tolist(),
        "candidates": len(poses),
        "valid": num_valid,
        "invalid": {"depth": scores.invalid_depth, "back_faces": scores.invalid_back_faces},
        "score_size": [
            max(1, camera.width // options.score_scale),
            max(1, camera.height // options.score_scale),
        ],
        "scored_coverage": float(sum(gains) / mesh.num_vertices),
        "views": views,
    }


def render_scene(scene: SceneRef, root: Path, options: RenderOptions = RenderOptions(), force: bool = False,
                 nthreads: int = 0, reporter: Reporter = NULL) -> RenderResult:  # fmt: skip
    """Render one scene's view set into ``views_dir(root, scene.id, options.poses)``."""
    options.check()
    start = time.perf_counter()
    out = views_dir(Path(root), scene.id, options.poses)
    settings = asdict(options)
    inputs = _inputs(scene, options)
    if not force and (out / VIEWS_JSON).is_file():
        done = _matches(out / VIEWS_JSON, settings, inputs)
        if done is not None and all(
            view_complete(out, v["name"], done["label_images"]) for v in done["views"]
        ):
            return RenderResult(scene.id, out, True, _stats(done, time.perf_counter() - start))

    mesh = scene.read_mesh()
    if mesh.is_point_cloud:
        raise InputError("has no faces: rendering needs a triangle mesh", scene.mesh_path)
    labels, label_source = _labels(scene, mesh)
    caster = RayCaster(mesh.vertices, mesh.faces, nthreads)
    camera = scan_camera(scene, options.intrinsics, options.width, options.height)

    plan = None if force else _matches(out / PLAN_JSON, settings, inputs)
    resume = plan is not None
    if plan is None:
        if options.poses == "sfm":
            plan = _sfm_plan(scene, options, camera)
        else:
            plan = _synthetic_plan(scene, mesh, caster, camera, options, reporter)
        plan = {"format": FORMAT_VERSION, "settings": settings, "inputs": inputs, **plan}
        write_json(out / PLAN_JSON, plan)
    (out / VIEWS_JSON).unlink(missing_ok=True)

    with_labels = labels is not None
    remove_stale(out, [v["name"] for v in plan["views"]], with_labels)
    shader = Shader(mesh.faces, mesh.colors, labels, options.shading)
    views = _render_views(out, plan["views"], caster, camera, shader, resume, options, reporter, scene.id)
    total = views[-1]["coverage"] if views else 0.0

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
        "label_images": with_labels,
        "labels": label_source or "none: the scene has no ground truth, so no label images",
        **{k: v for k, v in plan.items() if k not in ("format", "views", "settings", "inputs")},
        "selected": len(views),
        "coverage": total,
        "views": views,
        "settings": settings,
        "inputs": inputs,
    }
    write_json(out / VIEWS_JSON, meta)
    (out / PLAN_JSON).unlink(missing_ok=True)
    return RenderResult(scene.id, out, False, _stats(meta, time.perf_counter() - start))


def _render_views(out: Path, planned: list[dict[str, Any]], caster: RayCaster, camera: Camera, shader: Shader,
                  resume: bool, options: RenderOptions, reporter: Reporter, scene_id: str) -> list[dict[str, Any]]:  # fmt: skip
    """Cast every planned view at full size, write its files (on a resumed plan: unless they exist)
    and return the view records with their new-vertex counts and the running vertex coverage."""
    num_vertices = len(caster.vertices)
    with_labels = shader.corner_labels is not None
    marker = VertexMarker(caster.faces, num_vertices)
    covered = np.zeros(num_vertices, dtype=bool)
    rays = np.empty((camera.height, camera.width, 6), dtype=np.float32)
    total = 0
    views = []
    with reporter.task(
        f"{scene_id}: rendering {len(planned)} {options.poses} views", total=len(planned)
    ) as advance:
        for view in planned:
            pose = np.array(view["pose"], dtype=np.float64)
            pinhole_rays(camera.intrinsic, pose, camera.width, camera.height, out=rays)
            hits = caster.cast_rays(rays)
            seen = marker.seen(hits)
            new = int(np.count_nonzero(~covered[seen]))
            covered[seen] = True
            total += new
            if not (resume and view_complete(out, view["name"], with_labels)):
                write_view(out, view["name"], pose, shader.shade(hits, rays[..., 3:]), options.jpeg_quality)
            entry = {k: v for k, v in view.items() if k != "pose"}
            views.append({**entry, "new_vertices": new, "coverage": total / num_vertices})
            advance(1, coverage=total / num_vertices)
    return views


def _stats(meta: dict[str, Any], seconds: float) -> dict[str, Any]:
    return {"source": meta["source"], "candidates": meta["candidates"], "valid": meta["valid"],
            "views": meta["selected"], "coverage": meta["coverage"], "label_images": meta["label_images"],
            "seconds": round(seconds, 3)}  # fmt: skip
