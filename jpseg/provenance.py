"""What made a scene's image features, and what point weights record of it (``training.pipeline``
in ``weights_format.md``): the image network, pose source and view settings behind the features,
the feature format, the synthetic generator's version and the scene ids.

Three users, one record: the back-projection stage's stamp holds it for each scene
(:func:`features_pipeline`); a training records the one its scenes share
(:func:`training_pipeline`); predict takes it back from the weights as its defaults and refuses
another pipeline unless told (:func:`resolve_pipeline`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from jpseg.errors import InputError, OptionError
from jpseg.io.layout import features_dir
from jpseg.io.scannet import SceneRef
from jpseg.io.stamp import Stamp, read_stamp, sha256
from jpseg.progress import NULL, Reporter
from jpseg.render.options import RenderOptions, ViewSize
from jpseg.weights import BUNDLED_IMAGE, bundled_weights


def backprojection_stamp(folder: Path) -> Stamp:
    """The stamp the backproject stage wrote beside a scene's features, or an InputError."""
    stamp = read_stamp(folder)
    if stamp is None or stamp.stage != "backproject":
        raise InputError(
            "features have no back-projection stamp (made by an older jpseg?): run `jpseg backproject` again",
            folder,
        )
    return stamp


def features_pipeline(out_root: Path, scene_id: str, source: str) -> dict[str, Any]:
    """What made a scene's image features, from the stamp of its back-projection: the pose source,
    the views' render settings, the image network (name, hash) and ``features`` (the stage's format
    version and its other settings)."""
    stamp = backprojection_stamp(features_dir(out_root, scene_id, source))
    image = stamp.weights.get("image", {})
    rest = {k: v for k, v in stamp.settings.items() if k not in ("source", "views")}
    return {
        "source": stamp.settings.get("source"),
        "views": stamp.settings.get("views"),
        "image_weights": {"name": image.get("name"), "sha256": image.get("sha256")},
        "features": {"version": stamp.version, **rest},
    }


def generator_version(ref: SceneRef) -> int | None:
    """The synthetic generator's version of a scene, from the ``synth.json`` in its folder's parent
    or grandparent (``<root>/<id>/`` or ``<root>/scans/<id>/``); None for a real scan."""
    from jpseg.synth.dataset import MANIFEST, read_manifest

    folder = ref.folder or ref.mesh_path.parent
    for root in (folder.parent, folder.parent.parent):
        if (root / MANIFEST).is_file():
            entry = read_manifest(root).get("scenes", {}).get(ref.id) or {}
            return entry.get("settings", {}).get("generator")
    return None


def training_pipeline(
    train: list[SceneRef], val: list[SceneRef], out_root: Path | None, source: str, image_features: bool
) -> dict[str, Any]:
    """The ``training.pipeline`` of point weights. With image features, every scene's
    back-projection must agree (else an InputError naming the scene and the difference); without
    them the image fields are None."""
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
                    f"image features {differs} than those of {first.id}: back-project every scene with the "
                    "same views and image weights",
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


@dataclass(frozen=True)
class Pipeline:
    """What makes a scene's point-network inputs: the image weights, pose source and views (all
    None for a network that uses no image features), and whether the image network's BatchNorms
    are adapted to each scene's views (``jpseg backproject --adapt-bn``), as in the training."""

    image_weights: Path | None
    source: str | None
    views: RenderOptions | None
    adapt_bn: bool = False


def resolve_pipeline(
    meta: dict[str, Any],
    uses_image_features: bool,
    weights: Path,
    *,
    image_weights: Path | None = None,
    source: str | None = None,
    max_views: int | None = None,
    view_size: ViewSize | None = None,
    allow_mismatch: bool = False,
    reporter: Reporter = NULL,
) -> Pipeline:
    """The image network, pose source and view settings for point weights with metadata ``meta``:
    what they record, unless the arguments say otherwise; a difference from the record is an
    InputError unless ``allow_mismatch`` (then a warning). Weights that record none get the render
    stage's defaults and the bundled image network, with a warning."""
    if not uses_image_features:
        return Pipeline(None, None, None)
    recorded = (meta.get("training") or {}).get("pipeline") or {}
    views = RenderOptions.from_stamp_settings(recorded["views"]) if recorded.get("views") else RenderOptions()
    if not recorded:
        reporter.warn(
            f"{weights}: these point weights do not record the image network and views of their training; "
            f"using the bundled image network and the render defaults ({views.view_size} views"
            + (f", at most {views.max_views}" if views.max_views else "")
            + "): pass --view-size, --max-views and --image-weights to match them"
        )
    problems: list[str] = []
    source = source or recorded.get("source") or views.poses
    if recorded.get("source") not in (None, source):
        problems.append(f"--source {source}: they were trained on {recorded['source']} views")
    views = replace(views, poses=source)
    if source == "sfm":
        if max_views is not None:
            raise OptionError("--max-views", "selects synthetic views; SfM views are every frame kept")
        views = replace(views, max_views=None, coverage=None)
    if source == "synthetic" and max_views is not None and max_views != views.max_views:
        problems.append(
            f"--max-views {max_views}: they were trained on features of "
            + (f"{views.max_views} views" if views.max_views else "every view the greedy coverage picks")
        )
        views = replace(views, max_views=max_views)
    if view_size is not None and view_size != views.view_size:
        problems.append(f"--view-size {view_size}: they were trained on {views.view_size} views")
        views = replace(views, width=view_size.width, height=view_size.height)
    image = _image_weights(image_weights, recorded.get("image_weights") or {}, weights, problems)
    if problems and recorded:
        message = f"{weights}: these point weights do not match {'; '.join(problems)}"
        if not allow_mismatch:
            raise InputError(message + " (pass --allow-mismatch to run anyway)")
        reporter.warn(message + " (--allow-mismatch)")
    return Pipeline(image, source, views, bool((recorded.get("features") or {}).get("adapt_bn", False)))


def _image_weights(option: Path | None, recorded: dict[str, Any], weights: Path, problems: list[str]) -> Path:
    """The image weights: the option, else the bundled file when it is the recorded one."""
    want = recorded.get("sha256")
    if option is not None:
        path = Path(option)
        if want is not None and sha256(path) != want:
            problems.append(
                f"--image-weights {path.name}: they were trained on features of {recorded.get('name')}"
            )
        return path
    path = bundled_weights(BUNDLED_IMAGE)
    if want is not None and sha256(path) != want:
        raise InputError(
            f"these point weights were trained on features of the image network {recorded.get('name')} "
            f"(sha256 {want[:12]}...): pass --image-weights",
            weights,
        )
    return path
