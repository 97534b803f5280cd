"""Labels -> palette colours: labelled meshes for viewing."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jpseg.classes import NYU40_NAMES, PALETTE, VALID_CLASS_IDS, palette_colors
from jpseg.errors import InputError
from jpseg.io.benchmark import read_labels
from jpseg.io.mesh import Mesh, read_mesh, write_labelled_ply


def load_labelled(
    mesh_path: str | Path, labels_path: str | Path | None = None, required: bool = True
) -> Mesh:
    """A mesh with per-vertex nyu40 labels: from its own ``label`` property or a benchmark ``.txt``
    (with ``required=False`` a mesh without labels is returned as it is)."""
    mesh = read_mesh(mesh_path)
    if labels_path is not None:
        mesh.labels = read_labels(labels_path, mesh.num_vertices).astype(np.int32)
    elif mesh.labels is None and required:
        raise InputError("mesh has no 'label' vertex property; pass --labels FILE.txt", mesh_path)
    return mesh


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
