"""The render stage: one scene's view set from SfM or synthetic poses.

Synthetic candidates are scored at reduced resolution; the greedy coverage then renders each view
it picks at full size right away, and the vertices that full-size view sees count as covered.
``started.json`` (settings and inputs) is written before the first image and ``views.json`` last,
so an interrupted run resumes, keeping the views already written; a rerun with the same inputs and
settings does nothing unless ``force``.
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
from jpseg.io.layout import POSE_SOURCES, file_stamp, views_dir
from jpseg.io.mesh import Mesh
from jpseg.io.scannet import AGGREGATION_SUFFIX, LABELS_SUFFIX, SEGS_SUFFIX, SceneRef, format_matrix
from jpseg.progress import NULL, Reporter
from jpseg.render.cameras import HEIGHT, WIDTH, Camera, scan_camera, sfm_poses, stored_pose, synthetic_poses
from jpseg.render.coverage import VertexMarker, greedy_coverage, score_candidates
from jpseg.render.images import SHADINGS, Shader
from jpseg.render.raycast import RayCaster, pinhole_rays
from jpseg.render.views import FORMAT_VERSION, VIEWS_JSON, remove_stale, view_complete, view_file, write_view

STARTED_JSON = "started.json"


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
            out[str(p.resolve())] = file_stamp(p)
        elif p.is_dir():
            out[str(p.resolve())] = [sum(1 for _ in p.iterdir()), p.stat().st_mtime_ns]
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


class _ViewRenderer:
    """Renders views at full size one after the other: names them by rank, writes their files
    and keeps the running vertex coverage."""

    def __init__(self, out: Path, caster: RayCaster, camera: Camera, shader: Shader, resume: bool,
                 quality: int):  # fmt: skip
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


def _render_sfm(scene: SceneRef, options: RenderOptions, camera: Camera, renderer: _ViewRenderer,
                reporter: Reporter) -> dict[str, Any]:  # fmt: skip
    sfm = sfm_poses(scene, options.frame_skip, camera)
    with reporter.task(
        f"{scene.id}: rendering {len(sfm.frames)} SfM views", total=len(sfm.frames)
    ) as advance:
        for frame, pose in zip(sfm.frames, sfm.poses, strict=True):
            renderer.render(stored_pose(pose), {"frame": int(frame)})
            advance(1, coverage=renderer.coverage)
    return {"pose_source": str(sfm.source), "frames": sfm.total_frames, "candidates": sfm.scheduled,
            "valid": len(sfm.frames), "invalid": {"pose": sfm.invalid}}  # fmt: skip


def _render_synthetic(scene: SceneRef, mesh: Mesh, caster: RayCaster, camera: Camera, options: RenderOptions,
                      renderer: _ViewRenderer, reporter: Reporter) -> dict[str, Any]:  # fmt: skip
    alignment = scene.axis_alignment()
    candidates = synthetic_poses(mesh.vertices, alignment)
    poses = np.array([stored_pose(p) for p in candidates.poses])
    with reporter.task(f"{scene.id}: scoring {len(poses)} candidate views", total=len(poses)) as advance:
        scores = score_candidates(caster, camera.intrinsic, poses, camera.width, camera.height,
                                  options.score_scale, advance=advance)  # fmt: skip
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
            record = {"candidate": i, "height": h, "cell": [int(ix), int(iy)], "attitude": att, "azimuth": az,
                      "scored_new_vertices": gain}  # fmt: skip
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

    stamp = {"format": FORMAT_VERSION, "settings": settings, "inputs": inputs}
    resume = not force and _matches(out / STARTED_JSON, settings, inputs) is not None
    (out / VIEWS_JSON).unlink(missing_ok=True)
    write_json(out / STARTED_JSON, stamp)
    shader = Shader(mesh.faces, mesh.colors, labels, options.shading)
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
        "settings": settings,
        "inputs": inputs,
    }
    write_json(out / VIEWS_JSON, meta)
    (out / STARTED_JSON).unlink(missing_ok=True)
    return RenderResult(scene.id, out, False, _stats(meta, time.perf_counter() - start))


def _stats(meta: dict[str, Any], seconds: float) -> dict[str, Any]:
    return {"source": meta["source"], "candidates": meta["candidates"], "valid": meta["valid"],
            "views": meta["selected"], "coverage": meta["coverage"], "label_images": meta["label_images"],
            "seconds": round(seconds, 3)}  # fmt: skip
