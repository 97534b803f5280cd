"""The Options of the commands: the single source of their settings and defaults, each with
``check()``. Light to import, so the CLI builds its options from these fields without loading torch
or open3d (``RenderOptions`` lives in :mod:`jpseg.render.options`, ``WindowSettings`` in
:mod:`jpseg.points.settings`, the trainings' in :mod:`jpseg.train.config`, for the same reason)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from jpseg.device import check_device
from jpseg.errors import InputError, OptionError, UsageError
from jpseg.io.layout import POSE_SOURCES, output_root, predictions_dir, reports_dir, scene_id_problem
from jpseg.io.scannet import SceneRef, check_split, data_root_from, resolve_scenes
from jpseg.options import (
    SEED_RANGE,
    check_settings,
    data_root_setting,
    device_setting,
    out_setting,
    setting,
    split_setting,
)
from jpseg.points.settings import WindowSettings
from jpseg.render.options import ViewSize, view_size_setting

UP_AXES = ("auto", "z", "y")
#: how predict turns per-vertex probabilities into labels (see jpseg.segments)
VOTES = ("vertex", "segments")
#: what --help says of predict's settings that the point weights record
FROM_WEIGHTS = "what the point weights record"


def parse_shard(text: str) -> tuple[int, int]:
    """``"1/4"`` -> ``(1, 4)``; ValueError for text of another shape."""
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ValueError("use I/N, e.g. 0/4") from None
    return i, n


@dataclass(frozen=True)
class Scenes:
    """The scenes a per-scene command runs on (paths and/or a split) and the output root it writes."""

    paths: tuple[str, ...] = setting((), "Scene folders, mesh files or glob patterns.", argument=True)
    data_root: Path | None = data_root_setting()
    split: str | None = split_setting()
    scene_id: str | None = setting(
        None, "Scene id for the one PATH.", flags="--id", shown="its folder or file name"
    )
    shard: tuple[int, int] | None = setting(
        None,
        "Take scenes I, I+N, I+2N, ... (I/N, 0-based) to spread a split over jobs.",
        parse=parse_shard,
        metavar="I/N",
    )
    out: Path | None = out_setting()
    force: bool = setting(False, "Redo finished work, even where it is up to date.")

    def check(self) -> None:
        """UsageError for a selection that names no scene or misuses ``--id``/``--shard``."""
        check_settings(self)
        if not self.paths and self.split is None:
            raise UsageError("give scenes (PATHS) or --split")
        if self.split is not None:
            check_split(self.split)
        if self.scene_id is not None:
            if len(self.paths) != 1 or self.split is not None:
                raise UsageError("--id names one scene: give exactly one PATH and no --split")
            if problem := scene_id_problem(self.scene_id):
                raise OptionError("--id", problem)
        if self.shard is not None and not 0 <= self.shard[0] < self.shard[1]:
            raise OptionError("--shard", f"need 0 <= I < N, got {self.shard[0]}/{self.shard[1]}")

    def root(self) -> Path:
        return output_root(self.out)

    def refs(self) -> list[SceneRef]:
        """The scenes, ``--id`` renaming the one PATH, this shard's share."""
        self.check()
        data_root = data_root_from(self.data_root)
        scenes = resolve_scenes(self.paths, data_root, self.split)
        if not scenes:  # (an empty split file: jpseg synth writes them for small sets)
            raise InputError(f"the {self.split} split lists no scenes", data_root)
        if self.scene_id is not None:
            if scenes[0].folder is not None:
                raise UsageError("--id names a bare mesh; a scene folder's id is its folder name")
            scenes = [replace(scenes[0], id=self.scene_id)]
        return scenes[self.shard[0] :: self.shard[1]] if self.shard else scenes


@dataclass(frozen=True)
class BackprojectOptions:
    """Settings of one back-projection; ``weights`` None means the bundled image weights."""

    weights: Path | None = setting(None, "Image-network weights.", shown="the bundled demo weights")
    source: str = setting("synthetic", "Which rendered view set to use.", choices=POSE_SOURCES)
    labels: bool = setting(
        False, "Also write the 2D-only prediction (the paper's DeepLab baseline) to OUT/predictions-2d/."
    )
    adapt_bn: bool = setting(
        False,
        "Re-estimate the 2D network's BatchNorm statistics on each scene's own views before "
        "back-projecting (test-time adaptation to the scene's colours and exposure).",
    )
    batch_size: int = setting(8, "Views per network batch.", min=1)
    threads: int = setting(0, "Ray-casting threads (0 = all).", min=0)
    device: str = device_setting()

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
        check_device(self.device)

    def weights_path(self) -> Path:
        from jpseg.weights import BUNDLED_IMAGE, bundled_weights

        return Path(self.weights) if self.weights is not None else bundled_weights(BUNDLED_IMAGE)


@dataclass(frozen=True)
class PredictOptions:
    """Everything ``jpseg predict`` decides for a scene besides the scene itself. ``None`` means
    "what the point weights record" (bundled weights when ``weights`` is None)."""

    weights: Path | None = setting(None, "Point-network weights.", shown="the bundled demo weights")
    image_weights: Path | None = setting(
        None, "Image-network weights (the bundled demo file when it is the recorded one).", shown=FROM_WEIGHTS
    )
    source: str | None = setting(
        None, "Views whose image features are used.", choices=POSE_SOURCES, shown=FROM_WEIGHTS
    )
    max_views: int | None = setting(None, "At most this many synthetic views.", min=1, shown=FROM_WEIGHTS)
    view_size: ViewSize | None = view_size_setting(None, shown=FROM_WEIGHTS)
    windows: WindowSettings = field(default_factory=WindowSettings)
    up: str = setting(
        "auto",
        "Up axis of bare meshes; auto: y for glTF/GLB (their specification), else the axis the floor "
        "faces (one line says which and why).",
        choices=UP_AXES,
    )
    scale: float = setting(1.0, "Multiply coordinates (to metres).", above=0)
    max_windows: int = setting(
        5000, "Refuse scenes that need more windows (a mesh in millimetres without --scale).", min=1
    )
    vote: str | None = setting(
        None,
        "vertex: each vertex its most probable class; segments: every patch of the mesh's "
        "over-segmentation (ScanNet's segmentator on the normals) the class most probable over it.",
        choices=VOTES,
        shown=f"{FROM_WEIGHTS}, else vertex",
    )
    geometry_weights: Path | None = setting(
        None,
        "A geometry-only point network (no image features) whose class probabilities are blended "
        "with the point network's, --geometry-share of them.",
        shown=f"{FROM_WEIGHTS}, else the bundled geometry-only network",
    )
    geometry_share: float | None = setting(
        None,
        "Share of the geometry-only network in the blended class probabilities; 0: no blend.",
        min=0,
        max=1,
        shown=f"{FROM_WEIGHTS}, else 0",
    )
    save_scores: bool = setting(False, "Also write per-vertex class probabilities (float16 .npy).")
    device: str = device_setting()
    allow_mismatch: bool = setting(
        False,
        "Run even when image weights, pose source or view settings differ from those the point weights "
        "record.",
    )
    resume: bool = setting(
        False, "Keep finished predictions whose inputs and settings are unchanged.", flags="--continue"
    )

    def check(self) -> None:
        """Raise OptionError (naming the option) for settings that cannot work."""
        check_settings(self)
        check_device(self.device)
        self.windows.check()

    def weights_path(self) -> Path:
        from jpseg.weights import BUNDLED_POINTS, bundled_weights

        return Path(self.weights) if self.weights is not None else bundled_weights(BUNDLED_POINTS)


@dataclass(frozen=True)
class EvaluateOptions:
    """What to score: ``pred`` (default ``<out>/predictions``) against ``gt`` or a ``split``."""

    pred: Path | None = setting(None, "Folder of <scene>.txt or <scene>_labels.ply.", argument=True)
    gt: Path | None = setting(None, "Folder of ground-truth <scene>.txt files.")
    split: str | None = split_setting("Take ground truth from the scenes of this split.")
    data_root: Path | None = data_root_setting()
    out: Path | None = out_setting()
    output_file: Path | None = setting(
        None, "Where to write the report.", shown="reports/<PRED name>.txt beside PRED, plus .json"
    )
    partial: bool = setting(
        False,
        "With --split: score the scenes that have predictions (and are in the data root), skip the rest.",
    )

    def check(self) -> None:
        if (self.gt is None) == (self.split is None):
            raise OptionError("--gt", "give exactly one of --gt DIR or --split NAME")
        if self.split is not None:
            check_split(self.split)

    def pred_dir(self) -> Path:
        return Path(self.pred) if self.pred is not None else predictions_dir(output_root(self.out))

    def report_paths(self) -> tuple[Path, Path]:
        """The official-layout report and its JSON twin."""
        pred = self.pred_dir()
        report = (
            Path(self.output_file)
            if self.output_file
            else reports_dir(pred.resolve().parent) / f"{pred.resolve().name}.txt"
        )
        json_path = report.with_suffix(".json")
        if json_path == report:
            json_path = report.with_name(report.name + ".summary.json")
        return report, json_path


@dataclass(frozen=True)
class ColorizeOptions:
    """What ``jpseg colorize`` writes from a labelled mesh (or prints: the legend)."""

    mesh: Path | None = setting(None, "A labelled PLY, or any mesh with --labels.", argument=True)
    output: Path | None = setting(None, "Coloured PLY to write.", flags=("-o", "--output"))
    labels: Path | None = setting(None, "Benchmark .txt with one nyu40 id per vertex.")
    preview: Path | None = setting(
        None,
        "Also write a PNG: an oblique bird's-eye view with the ceiling cut away (labels, else mesh colours).",
    )
    confidence: bool = setting(
        False,
        "With --preview: darken each vertex by how unsure the prediction is (jpseg predict's "
        "'confidence' property): where to look first when fixing labels.",
    )
    legend: bool = setting(False, "Print the colour table.")
    all_classes: bool = setting(False, "With --legend: all 41 nyu40 ids, not only the 20 benchmark classes.")

    def check(self) -> None:
        """UsageError for a combination that writes nothing or lacks its MESH."""
        if self.mesh is None:
            if not self.legend:
                raise UsageError("give a MESH (or --legend)")
            if self.output is not None or self.preview is not None or self.labels is not None:
                raise UsageError("-o/--output, --preview and --labels need a MESH")
        elif self.output is None and self.preview is None:
            raise UsageError(
                "--legend prints the palette on its own (jpseg colorize --legend); with a MESH also give "
                "-o/--output OUT.ply and/or --preview OUT.png"
                if self.legend
                else "give -o/--output OUT.ply and/or --preview OUT.png"
            )


@dataclass(frozen=True)
class ViewOptions:
    """What ``jpseg view`` shows and where it serves it."""

    paths: tuple[str, ...] = setting(
        (),
        "Labelled PLYs, output roots (every scene predicted there) or scene folders (their "
        "prediction under --out).",
        argument=True,
    )
    out: Path | None = setting(
        None, "Output root holding the scene folders' predictions.", shown="$JPSEG_OUT, else ./jpseg-out"
    )
    host: str = setting(
        "127.0.0.1", "Address to serve on (0.0.0.0: to every machine that can reach this one)."
    )
    port: int = setting(0, "Port to serve on.", shown="a free one", min=0, max=65535)
    max_faces: int = setting(
        1_000_000,
        "Faces drawn at most: a larger mesh is decimated for viewing, a point cloud thinned to as many "
        "points.",
        min=100,
    )

    def check(self) -> None:
        """UsageError without PATHS; OptionError for a value out of its bounds."""
        check_settings(self)
        if not self.paths:
            raise UsageError("give PATHS: labelled PLYs, output roots or scene folders")


@dataclass(frozen=True)
class SynthOptions:
    """A generated data set: how many scenes, the seed, the splits and what each scene holds."""

    out_dir: Path | None = setting(None, "Folder to write the data set to.", argument=True, required=True)
    scenes: int = setting(20, "Number of scenes.", flags=("--scenes", "-n"), min=1)
    seed: int = setting(0, "Random seed; the same seed gives the same bytes.", **SEED_RANGE)
    train: float | None = setting(
        None, "Fraction of the scenes in the train split.", min=0, max=1, shown="the rest"
    )
    val: float = setting(0.2, "Fraction of the scenes in the val split.", min=0, max=1)
    test: float = setting(0.1, "Fraction of the scenes in the test split.", min=0, max=1)
    sens: bool = setting(
        False, "Also write <id>.sens with colour and depth rendered along the trajectory (slow)."
    )
    spacing: float | None = setting(
        None, "Mesh grid spacing in metres.", min=0.01, max=0.5, shown="2-2.8 cm, as vh_clean_2"
    )
    frames: int | None = setting(None, "Trajectory frames per scene.", min=1, shown="from the path length")
    force: bool = setting(
        False,
        "Regenerate scenes that are already there, also over scenes made with another seed or settings.",
    )
    workers: int = setting(
        1, "Scenes generated at once, each in its own process (the bytes do not depend on it).", min=1
    )

    def check(self) -> None:
        check_settings(self)
        if self.out_dir is None:
            raise UsageError("give OUT_DIR, the folder to write the data set to")

    def fractions(self) -> tuple[float, float, float]:
        """(train, val, test); train defaults to what val and test leave."""
        train = max(0.0, 1.0 - self.val - self.test) if self.train is None else self.train
        return train, self.val, self.test
