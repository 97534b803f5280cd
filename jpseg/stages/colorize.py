"""Colouring a labelled mesh: the coloured PLY, the preview image and the legend's rows
(the colours themselves live in :mod:`jpseg.colorize`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from jpseg.colorize import check_outputs, colorize, display_colors, legend, load_labelled
from jpseg.errors import InputError
from jpseg.stages.options import ColorizeOptions


@dataclass
class ColorizeResult:
    """What was written (None: not asked for), of how many vertices, and the legend's rows."""

    output: Path | None
    preview: Path | None
    vertices: int | None
    legend: list[tuple[int, str, tuple[int, int, int]]] | None


def run(options: ColorizeOptions) -> ColorizeResult:
    """Write the coloured PLY and/or the preview of ``options.mesh``; the legend when asked."""
    options.check()
    check_outputs(
        {"input mesh": options.mesh, "--labels file": options.labels},
        {"--output": options.output, "--preview": options.preview},
    )
    rows = legend(not options.all_classes) if options.legend else None
    if options.mesh is None:
        return ColorizeResult(None, None, None, rows)
    labelled = load_labelled(options.mesh, options.labels, required=options.output is not None)
    if options.output is not None:
        colorize(labelled, options.output)
    if options.preview is not None:
        from jpseg.render.preview import legend_strip, render_preview, write_preview

        if labelled.is_point_cloud:
            raise InputError("has no faces: a preview needs a triangle mesh", options.mesh)
        if options.confidence and labelled.confidence is None:
            raise InputError(
                "mesh has no 'confidence' vertex property (jpseg predict writes one)", options.mesh
            )
        colors = display_colors(labelled, options.confidence)
        image = render_preview(labelled.vertices, labelled.faces, colors)
        if labelled.labels is not None:  # which colour is which class, and how much of the scene
            image = np.concatenate([image, legend_strip(labelled.labels, image.shape[1])])
        write_preview(options.preview, image)
    return ColorizeResult(options.output, options.preview, labelled.num_vertices, rows)
