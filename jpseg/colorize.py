"""Labels -> palette colours: labelled meshes for viewing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jpseg.classes import NYU40_NAMES, PALETTE, VALID_CLASS_IDS, not_nyu40, palette_colors
from jpseg.errors import InputError, OptionError
from jpseg.io.atomic import same_file
from jpseg.io.benchmark import read_labels
from jpseg.io.mesh import Mesh, read_mesh, write_labelled_ply


def load_labelled(
    mesh_path: str | Path, labels_path: str | Path | None = None, required: bool = True
) -> Mesh:
    """A mesh with per-vertex nyu40 labels: from its own ``label`` property or a benchmark ``.txt``
    (with ``required=False`` a mesh without labels is returned as it is). Labels outside nyu40's
    0..40 are refused, naming the first."""
    mesh = read_mesh(mesh_path)
    if labels_path is not None:
        labels = read_labels(labels_path, mesh.num_vertices)
        bad = _first_foreign(labels)
        if bad is not None:
            raise InputError(f"line {bad + 1} holds {labels[bad]}, not a nyu40 id (0-40)", labels_path)
        mesh.labels = labels.astype(np.int32)
    elif mesh.labels is None:
        if required:
            raise InputError("mesh has no 'label' vertex property; pass --labels FILE.txt", mesh_path)
    else:
        bad = _first_foreign(mesh.labels)
        if bad is not None:
            raise InputError(f"vertex {bad} has label {mesh.labels[bad]}, not a nyu40 id (0-40)", mesh_path)
    return mesh


def _first_foreign(labels: np.ndarray) -> int | None:
    """The index of the first label outside nyu40's 0..40, None if none."""
    outside = not_nyu40(labels)
    return int(outside.argmax()) if outside.any() else None


def check_outputs(inputs: dict[str, str | Path | None], outputs: dict[str, str | Path | None]) -> None:
    """OptionError, naming the output's option, for an output that is the same file as an input
    (``inputs``: description -> path) or as another output (``outputs``: option -> path); inputs
    are never modified."""
    given = [(option, Path(path)) for option, path in outputs.items() if path is not None]
    for k, (option, path) in enumerate(given):
        for what, source in inputs.items():
            if source is not None and same_file(path, source):
                raise OptionError(option, f"{path} is the {what}; inputs are never modified, write elsewhere")
        for other, earlier in given[:k]:
            if same_file(path, earlier):
                raise OptionError(option, f"{path} is also the {other} file")


def colorize(mesh: Mesh, out: str | Path) -> None:
    """Write ``mesh`` coloured by its labels with the NYU40 palette (labels and confidence kept)."""
    write_labelled_ply(out, mesh.vertices, mesh.faces, mesh.labels, mesh.confidence)


def display_colors(mesh: Mesh, confidence: bool = False) -> np.ndarray | None:
    """Colours to show a mesh in: the palette colours of its labels, else its own colours. With
    ``confidence`` the colours are darkened where the prediction is unsure: scaled by
    0.15 + 0.85 · confidence, so a vertex at confidence 0 is near black."""
    colors = palette_colors(mesh.labels) if mesh.labels is not None else mesh.colors
    if not confidence:
        return colors
    if colors is None:
        colors = np.full((mesh.num_vertices, 3), 255, np.uint8)
    shade = 0.15 + 0.85 * np.clip(mesh.confidence, 0.0, 1.0)[:, None]
    return (colors * shade + 0.5).astype(np.uint8)


def legend(benchmark_only: bool = True) -> list[tuple[int, str, tuple[int, int, int]]]:
    """(nyu40 id, name, rgb) rows of the palette."""
    ids = VALID_CLASS_IDS if benchmark_only else range(len(NYU40_NAMES))
    return [(i, NYU40_NAMES[i], tuple(int(c) for c in PALETTE[i])) for i in ids]
