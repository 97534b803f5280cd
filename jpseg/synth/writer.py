"""Write a generated scene in the exact ScanNet scan layout.

``<id>_vh_clean_2.ply`` (x y z float, red green blue alpha uchar, triangles), its
``.labels.ply`` (the same plus ``ushort label``, coloured by class), the over-segmentation and
aggregation JSON, ``<id>.txt`` metadata, and the exported trajectory (``pose/<i>.txt``,
``intrinsic/*.txt``) as ScanNet's SensReader writes them.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from jpseg.classes import palette_colors
from jpseg.io.atomic import write_text
from jpseg.io.mesh import ply_fields, write_ply
from jpseg.io.scannet import AGGREGATION_SUFFIX, LABELS_SUFFIX, MESH_SUFFIX, SEGS_SUFFIX, format_matrix
from jpseg.synth.scan import COLOR_INTRINSIC, COLOR_SIZE, DEPTH_INTRINSIC, DEPTH_SIZE
from jpseg.synth.scene import SynthScene

SEGMENTATION_PARAMS = {
    "kThresh": "0.01",
    "segMinVerts": "20",
    "minPoints": "750",
    "maxPoints": "30000",
    "thinThresh": "0.05",
    "flatThresh": "0.001",
    "minLength": "0.02",
    "maxLength": "1",
}


def scene_files(scene_id: str) -> list[str]:
    """Names (relative to the scene folder) of the files every generated scene has."""
    return [
        f"{scene_id}{MESH_SUFFIX}",
        f"{scene_id}{LABELS_SUFFIX}",
        f"{scene_id}{SEGS_SUFFIX}",
        f"{scene_id}{AGGREGATION_SUFFIX}",
        f"{scene_id}.txt",
        "intrinsic/intrinsic_depth.txt",
        "intrinsic/intrinsic_color.txt",
        "intrinsic/extrinsic_depth.txt",
        "intrinsic/extrinsic_color.txt",
    ]


def _vertex_fields(scene: SynthScene, rgb: np.ndarray) -> dict[str, np.ndarray]:
    return {**ply_fields(scene.vertices, rgb), "alpha": np.full(len(scene.vertices), 255, np.uint8)}


def metadata_text(scene: SynthScene) -> str:
    """``<id>.txt``: the ScanNet keys in alphabetical order."""
    fmt = lambda m: " ".join(f"{x:f}" for x in np.asarray(m, np.float64).ravel())  # noqa: E731
    meta = {
        "axisAlignment": fmt(scene.axis_alignment),
        "colorHeight": str(COLOR_SIZE[1]),
        "colorToDepthExtrinsics": fmt(np.eye(4)),
        "colorWidth": str(COLOR_SIZE[0]),
        "depthHeight": str(DEPTH_SIZE[1]),
        "depthWidth": str(DEPTH_SIZE[0]),
        "fx_color": f"{COLOR_INTRINSIC[0, 0]:f}",
        "fx_depth": f"{DEPTH_INTRINSIC[0, 0]:f}",
        "fy_color": f"{COLOR_INTRINSIC[1, 1]:f}",
        "fy_depth": f"{DEPTH_INTRINSIC[1, 1]:f}",
        "mx_color": f"{COLOR_INTRINSIC[0, 2]:f}",
        "mx_depth": f"{DEPTH_INTRINSIC[0, 2]:f}",
        "my_color": f"{COLOR_INTRINSIC[1, 2]:f}",
        "my_depth": f"{DEPTH_INTRINSIC[1, 2]:f}",
        "numColorFrames": str(len(scene.poses)),
        "numDepthFrames": str(len(scene.poses)),
        "numIMUmeasurements": "0",
        "sceneType": scene.scene_type,
    }
    return "".join(f"{k} = {v}\n" for k, v in sorted(meta.items()))


def _write_folder(target: Path, files: dict[str, str]) -> None:
    """Write a folder of many small text files atomically as a whole: fill a temporary sibling
    folder, then swap it into place (one rename instead of one per file)."""
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent))
    os.chmod(tmp, target.parent.stat().st_mode & 0o777)  # mkdtemp makes it private
    try:
        for name, text in files.items():
            (tmp / name).write_text(text)
        if target.exists():
            old = target.with_name(f".{target.name}.old")
            shutil.rmtree(old, ignore_errors=True)
            os.replace(target, old)
            os.replace(tmp, target)
            shutil.rmtree(old)
        else:
            os.replace(tmp, target)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def write_scene(folder: Path, scene: SynthScene) -> None:
    """Write every ScanNet file of ``scene`` into ``folder`` (each atomically)."""
    sid = scene.scene_id
    folder.mkdir(parents=True, exist_ok=True)
    _write_folder(folder / "pose", {f"{i}.txt": format_matrix(pose) for i, pose in enumerate(scene.poses)})
    for name, m in (
        ("intrinsic_depth", DEPTH_INTRINSIC),
        ("intrinsic_color", COLOR_INTRINSIC),
        ("extrinsic_depth", np.eye(4)),
        ("extrinsic_color", np.eye(4)),
    ):
        write_text(folder / "intrinsic" / f"{name}.txt", format_matrix(m))
    write_ply(
        folder / f"{sid}{MESH_SUFFIX}",
        _vertex_fields(scene, scene.colors),
        scene.faces,
        comments=("VCGLIB generated",),
    )
    labelled = _vertex_fields(scene, palette_colors(scene.labels))
    labelled["label"] = scene.labels.astype(np.uint16)
    write_ply(folder / f"{sid}{LABELS_SUFFIX}", labelled, scene.faces, comments=("MLIB generated",))
    segs = {
        "params": SEGMENTATION_PARAMS,
        "sceneId": f"{sid}_vh_clean_2",
        "segIndices": scene.segments.tolist(),
    }
    write_text(folder / f"{sid}{SEGS_SUFFIX}", json.dumps(segs))
    groups = [
        {"id": k, "objectId": k, "segments": segs_, "label": raw}
        for k, (raw, segs_) in enumerate(scene.groups)
    ]
    aggregation = {
        "sceneId": f"scannet.{sid}",
        "appId": "Aggregator.v2",
        "segGroups": groups,
        "segmentsFile": f"scannet.{sid}{SEGS_SUFFIX}",
    }
    write_text(folder / f"{sid}{AGGREGATION_SUFFIX}", json.dumps(aggregation))
    write_text(folder / f"{sid}.txt", metadata_text(scene))
