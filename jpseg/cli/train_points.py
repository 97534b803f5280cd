"""``jpseg train points``: train the joint point network."""

from __future__ import annotations

from typing import Any

import click
from rich.table import Table

from jpseg import api
from jpseg.cli.options import common_options, dataclass_options, json_option
from jpseg.cli.output import console, print_json, reporter
from jpseg.points.config import PRESETS, preset


@click.command("points")
@dataclass_options(*api.SETTINGS["train points"])
@click.option("--summary", is_flag=True, help="Print the presets' parameter counts and FLOPs, then exit.")
@json_option
@common_options
def command(summary: bool, as_json: bool, quiet: bool, **settings: Any) -> None:
    """Train the joint point network on labelled scenes (folders, meshes, or a --split).

    \b
    jpseg train points --summary
    jpseg train points --data-root synth/ --val-split val --preset lite --ablation global --steps 2000
    torchrun --nproc-per-node 4 -m jpseg train points --split train --val-split val   # DDP

    Image features (--ablation full) come from `jpseg backproject` under --out.
    """
    if summary:
        _print_summary(settings["ablation"], as_json)
        return
    result = api.train_points(reporter=reporter(quiet or as_json), **settings)
    if result.get("rank", 0) != 0:
        return
    if as_json:
        print_json({k: v for k, v in result.items() if k != "losses_this_session"})
    elif not quiet:
        best = result.get("best_val_miou")
        console.print(
            f"trained {result['steps']} steps; last loss {result.get('last_loss') or float('nan'):.4f}"
            + (f"; best val mIoU {best:.4f}" if best is not None else "")
            + f"; weights in {result['run_dir']}"
        )


def _print_summary(ablation: str, as_json: bool) -> None:
    from jpseg.points.network import JointNet, flop_count, parameter_counts

    rows = []
    for name in PRESETS:
        cfg = preset(name, ablation)
        counts = parameter_counts(JointNet(cfg))
        rows.append(
            {
                "preset": name,
                "ablation": ablation,
                **counts,
                "gflop_per_window": flop_count(cfg) / 1e9,
                "points": cfg.num_points,
                "scene_points": cfg.scene_points,
            }
        )
    if as_json:
        print_json(rows)
        return
    table = Table(title=f"joint network presets (ablation {ablation})")
    for col in ("preset", "local enc.", "scene enc.", "decoder", "head", "total", "GFLOP"):
        table.add_column(col, justify="right" if col != "preset" else "left")
    for r in rows:
        parts = (r[k] for k in ("local_encoder", "scene_encoder", "decoder", "head", "total"))
        table.add_row(r["preset"], *(f"{p:,}" for p in parts), f"{r['gflop_per_window']:.2f}")
    console.print(table)
