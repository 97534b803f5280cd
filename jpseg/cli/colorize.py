"""``jpseg colorize``: colour a mesh by its labels."""

from __future__ import annotations

from pathlib import Path

import click
from rich.table import Table

from jpseg.cli.common import common_options, console, stdout_console
from jpseg.colorize import check_outputs, colorize, display_colors, legend, load_labelled
from jpseg.errors import InputError


@click.command("colorize")
@click.argument("mesh", required=False, type=click.Path(path_type=Path))
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Coloured PLY to write.")
@click.option(
    "--labels",
    "labels_path",
    type=click.Path(path_type=Path),
    help="Benchmark .txt with one nyu40 id per vertex.",
)
@click.option(
    "--preview",
    type=click.Path(path_type=Path),
    help="Also write a PNG: an oblique bird's-eye view with the ceiling cut away (labels, else mesh colours).",
)
@click.option(
    "--confidence",
    "by_confidence",
    is_flag=True,
    help="With --preview: darken each vertex by how unsure the prediction is (jpseg predict's "
    "'confidence' property): where to look first when fixing labels.",
)
@click.option("--legend", "show_legend", is_flag=True, help="Print the colour table.")
@click.option(
    "--all-classes", is_flag=True, help="With --legend: all 41 nyu40 ids, not only the 20 benchmark classes."
)
@common_options
def command(
    mesh: Path | None,
    output: Path | None,
    labels_path: Path | None,
    preview: Path | None,
    by_confidence: bool,
    show_legend: bool,
    all_classes: bool,
    quiet: bool,
) -> None:
    """Colour MESH (a labelled PLY, or any mesh with --labels) with ScanNet's NYU40 palette.

    \b
    jpseg colorize scene_labels.ply -o colored.ply
    jpseg colorize scene.ply --labels scene.txt -o colored.ply
    jpseg colorize scene_labels.ply --preview scene.png
    jpseg colorize scene_labels.ply --preview unsure.png --confidence   # dark = low confidence
    jpseg colorize --legend
    """
    if mesh is None:
        if not show_legend:
            raise click.UsageError("give a MESH (or --legend)")
        if output is not None or preview is not None or labels_path is not None:
            raise click.UsageError("-o/--output, --preview and --labels need a MESH")
    elif output is None and preview is None:
        raise click.UsageError(
            "--legend prints the palette on its own (jpseg colorize --legend); with a MESH also give "
            "-o/--output OUT.ply and/or --preview OUT.png"
            if show_legend
            else "give -o/--output OUT.ply and/or --preview OUT.png"
        )
    check_outputs(
        {"input mesh": mesh, "--labels file": labels_path}, {"--output": output, "--preview": preview}
    )
    if show_legend:
        table = Table(title="NYU40 palette")
        for col in ("id", "class", "rgb", ""):
            table.add_column(col)
        for i, name, (r, g, b) in legend(not all_classes):
            table.add_row(str(i), name, f"{r:3d} {g:3d} {b:3d}", f"[on rgb({r},{g},{b})]      [/]")
        stdout_console.print(table)
    if mesh is None:
        return
    labelled = load_labelled(mesh, labels_path, required=output is not None)
    if output is not None:
        colorize(labelled, output)
        if not quiet:
            console.print(f"wrote {output} ({labelled.num_vertices} vertices)")
    if preview is not None:
        from jpseg.render.preview import render_preview, write_preview

        if labelled.is_point_cloud:
            raise InputError("has no faces: a preview needs a triangle mesh", mesh)
        if by_confidence and labelled.confidence is None:
            raise InputError("mesh has no 'confidence' vertex property (jpseg predict writes one)", mesh)
        write_preview(
            preview,
            render_preview(labelled.vertices, labelled.faces, display_colors(labelled, by_confidence)),
        )
        if not quiet:
            console.print(f"wrote {preview}")
