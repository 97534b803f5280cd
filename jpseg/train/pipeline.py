"""What point weights record about the data they were trained on (``training.pipeline`` in
``weights_format.md``): the image network, pose source and view settings that made the image
features, the feature format, the synthetic generator's version and the scene ids. Predict takes
these as its defaults and refuses a pipeline that does not match.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from jpseg.errors import InputError
from jpseg.io.layout import features_dir
from jpseg.io.scannet import SceneRef
from jpseg.io.stamp import Stamp, feature_pipeline
from jpseg.points.data import backprojection_stamp
from jpseg.synth.dataset import MANIFEST, read_manifest


def features_pipeline(out_root: Path, scene_id: str, source: str) -> dict[str, Any]:
    """What made a scene's image features, from the stamp of its back-projection:
    :func:`jpseg.io.stamp.feature_pipeline` (pose source, views, image network) plus ``features``
    (the stage's format version and its other settings)."""
    stamp = backprojection_stamp(features_dir(out_root, scene_id, source))
    rest = {k: v for k, v in stamp.settings.items() if k not in ("source", "views")}
    return {**feature_pipeline(stamp), "features": {"version": stamp.version, **rest}}


def generator_version(ref: SceneRef) -> int | None:
    """The synthetic generator's version of a scene, from the ``synth.json`` in its folder's parent
    or grandparent (``<root>/<id>/`` or ``<root>/scans/<id>/``); None for a real scan."""
    folder = ref.folder or ref.mesh_path.parent
    for root in (folder.parent, folder.parent.parent):
        if (root / MANIFEST).is_file():
            entry = read_manifest(root).get("scenes", {}).get(ref.id) or {}
            return entry.get("settings", {}).get("generator")
    return None


def training_pipeline(
    train: list[SceneRef], val: list[SceneRef], out_root: Path | None, source: str, image_features: bool
) -> dict[str, Any]:
    """The ``training.pipeline`` of point weights (``weights_format.md``). With image features,
    every scene's back-projection must agree (else an InputError naming the scene and the
    difference); without them the image fields are None."""
    pipeline: dict[str, Any] = {"source": None, "views": None, "image_weights": None, "features": None}
    if image_features:
        first = None
        for ref in [*train, *val]:
            made = features_pipeline(out_root, ref.id, source)
            if first is None:
                first, pipeline = ref, made
                continue
            # Stamp.mismatch words the difference ("made with other settings (views.width 320 -> 640)")
            differs = Stamp("features", 0, settings=made).mismatch(Stamp("features", 0, settings=pipeline))
            if differs:
                raise InputError(
                    f"image features {differs} than those of {first.id}: back-project every "
                    "scene with the same views and image weights",
                    features_dir(out_root, ref.id, source),
                )
    versions = {ref.id: generator_version(ref) for ref in train}
    distinct = set(versions.values())
    return {
        **pipeline,
        "generator_version": distinct.pop() if len(distinct) == 1 else versions,
        "train_scenes": [r.id for r in train],
        "val_scenes": [r.id for r in val],
    }
