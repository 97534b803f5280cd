"""Options, output and progress shared by every subcommand."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import sys
from collections.abc import Callable, Iterator
from dataclasses import MISSING, fields, replace
from pathlib import Path
from typing import Any

import click
from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)

from jpseg.errors import InputError
from jpseg.io.layout import scene_id_problem
from jpseg.io.scannet import check_split, data_root_from, resolve_scenes
from jpseg.progress import NULL, Reporter


def _console(stderr: bool) -> Console:
    """A console that, when not writing to a terminal (a log file, a pipe), neither wraps nor cuts
    lines at 80 columns: scene ids and class names come out whole."""
    out = Console(stderr=stderr, highlight=False)
    return out if out.is_terminal else Console(stderr=stderr, highlight=False, width=1000, soft_wrap=True)


#: Where human-readable output goes (stdout stays free for ``--json``).
console = _console(stderr=True)
#: Primary output of a command (tables the user asked for).
stdout_console = _console(stderr=False)


class RichReporter:
    """A Reporter that draws rich progress bars on stderr."""

    def __init__(self) -> None:
        self._progress: Progress | None = None

    @contextlib.contextmanager
    def task(self, description: str, total: int | None = None) -> Iterator[Callable[..., None]]:
        progress = Progress(
            TextColumn("[bold]{task.description}"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            TimeRemainingColumn(),
            TextColumn("{task.fields[status]}"),
            console=console,
            transient=True,
            disable=not console.is_terminal,
        )
        with progress:
            tid = progress.add_task(description, total=total, status="")

            def advance(n: int = 1, **fields: Any) -> None:
                status = " ".join(
                    f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in fields.items()
                )
                progress.update(tid, advance=n, status=status)

            yield advance

    def info(self, message: str) -> None:
        console.print(message)

    def warn(self, message: str) -> None:
        console.print(f"[yellow]warning:[/yellow] {message}")


class QuietReporter:
    """Shows no progress or information, but keeps warnings."""

    task = NULL.task
    info = NULL.info

    def warn(self, message: str) -> None:
        console.print(f"warning: {message}")


def reporter(quiet: bool) -> Reporter:
    return QuietReporter() if quiet else RichReporter()


def common_options(func: Callable) -> Callable:
    """Add ``--quiet`` and ``--debug`` to a subcommand; they set ``ctx.obj`` for the error handler."""

    @click.option(
        "-q", "--quiet", is_flag=True, help="No progress bars or summaries (warnings and errors stay)."
    )
    @click.option("--debug", is_flag=True, help="Show the full traceback on errors.")
    @click.pass_context
    @functools.wraps(func)
    def wrapper(ctx: click.Context, *args: Any, quiet: bool, debug: bool, **kwargs: Any) -> Any:
        obj = ctx.ensure_object(dict)
        obj["debug"] = obj.get("debug", False) or debug
        obj["quiet"] = obj.get("quiet", False) or quiet
        return ctx.invoke(func, *args, quiet=obj["quiet"], **kwargs)

    return wrapper


#: ``--data-root``, the same in every command that takes ``--split``.
data_root_option = click.option(
    "--data-root", type=click.Path(path_type=Path), help="Scene folders for --split [$JPSEG_DATA_ROOT]."
)


def _val_split(_ctx: click.Context, _param: click.Parameter, value: str | None) -> str | None:
    if value is not None:
        check_split(value, "--val-split")
    return value


def training_scenes(val_split_help: str) -> Callable[[Callable], Callable]:
    """SCENES, ``--split``, ``--val``, ``--val-split`` and ``--data-root`` of the training commands."""
    options = [
        click.argument("scenes", nargs=-1),
        click.option("--split", help="Train on this split of --data-root [train, when no SCENES are given]."),
        click.option(
            "--val", "val_paths", multiple=True, help="A validation scene (folder or mesh); repeatable."
        ),
        click.option("--val-split", help=val_split_help, callback=_val_split),
        data_root_option,
    ]

    def decorate(func: Callable) -> Callable:
        for option in reversed(options):
            func = option(func)
        return func

    return decorate


def size_option(_ctx: click.Context, _param: click.Parameter, value: str) -> list[int]:
    """Click callback parsing ``WIDTHxHEIGHT`` into ``[width, height]``."""
    try:
        w, h = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"{value!r} is not WIDTHxHEIGHT (e.g. 160x120)") from None
    if w < 1 or h < 1:
        raise click.BadParameter(f"{value!r}: width and height must be positive")
    if max(w, h) > MAX_IMAGE_SIDE:
        raise click.BadParameter(f"{value!r}: width and height must be at most {MAX_IMAGE_SIDE}")
    return [w, h]


MAX_IMAGE_SIDE = 4096  # pixels; ScanNet's colour frames are 1296 x 968


class Finite(click.FloatRange):
    """A ``click.FloatRange`` that also refuses NaN and infinities (which its bounds let through)."""

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> float:
        number = super().convert(value, param, ctx)
        if not math.isfinite(number):
            self.fail(f"{value!r} is not a finite number", param, ctx)
        return number


#: A seed: numpy and torch take non-negative integers below 2**63.
SEED = click.IntRange(0, 2**63 - 1)


def print_json(obj: Any) -> None:
    """Machine-readable output on stdout (NaN and infinities become null, so that it is valid JSON)."""
    sys.stdout.write(json.dumps(_finite(obj), indent=2) + "\n")


def _finite(obj: Any) -> Any:
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    return obj


def field_default(cls: type, name: str) -> Any:
    """The default of dataclass ``cls``'s field ``name`` (the one place that default lives)."""
    f = next(f for f in fields(cls) if f.name == name)
    return f.default if f.default is not MISSING else f.default_factory()


def field_option(cls: type, name: str, *decls: str, **kwargs: Any) -> Callable[[Callable], Callable]:
    """A click option whose default is the dataclass field's (shown in --help unless None)."""
    default = field_default(cls, name)
    kwargs.setdefault("default", default)
    kwargs.setdefault("show_default", default is not None and default is not False)
    return click.option(*decls, **kwargs)


def scene_id_option(func: Callable) -> Callable:
    """``--id``: name the scene (one PATH) when its file name is not a unique id (``mesh.ply``)."""
    return click.option(
        "--id", "scene_id", help="Scene id for the one PATH (default: its folder or file name)."
    )(func)


def shard_option(func: Callable) -> Callable:
    return click.option(
        "--shard",
        callback=_shard,
        help="Take scenes I, I+N, I+2N, ... (I/N, 0-based) to spread a split over jobs.",
    )(func)


def _shard(_ctx: click.Context, _param: click.Parameter, value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    try:
        i, n = (int(x) for x in value.split("/"))
    except ValueError:
        raise click.BadParameter("use I/N, e.g. 0/4") from None
    if not 0 <= i < n:
        raise click.BadParameter(f"need 0 <= I < N, got {value}")
    return i, n


def select_scenes(
    paths: tuple[str, ...],
    data_root: Path | None,
    split: str | None,
    scene_id: str | None = None,
    shard: tuple[int, int] | None = None,
) -> list:
    """The scenes a command runs on: PATHS and/or a split, ``--id`` renaming the one PATH, a shard."""
    if not paths and split is None:
        raise click.UsageError("give scenes (PATHS) or --split")
    if scene_id is not None and (len(paths) != 1 or split is not None):
        raise click.UsageError("--id names one scene: give exactly one PATH and no --split")
    scenes = resolve_scenes(paths, data_root_from(data_root), split)
    if not scenes:  # (an empty split file: jpseg synth writes them for small sets)
        raise InputError(f"the {split} split lists no scenes", data_root_from(data_root))
    if scene_id is not None:
        if scenes[0].folder is not None:
            raise click.UsageError("--id names a bare mesh; a scene folder's id is its folder name")
        if problem := scene_id_problem(scene_id):
            raise click.BadParameter(problem, param_hint="'--id'")
        scenes = [replace(scenes[0], id=scene_id)]
    return scenes[shard[0] :: shard[1]] if shard else scenes


def for_each_scene(
    scenes: list,
    work: Callable[[Any], dict[str, Any]],
    rep: Reporter,
    describe: Callable[[dict[str, Any]], str] | None = None,
) -> tuple[list[dict[str, Any]], list[str]]:
    """Run ``work`` on every scene under one progress bar: (summaries, failed scene ids). With
    several scenes a scene's input error is a warning and the loop goes on; with one it is raised."""
    summaries, failed = [], []
    with rep.task("scenes", total=len(scenes)) as advance:
        for scene in scenes:
            try:
                summary = work(scene)
            except InputError as exc:
                if len(scenes) == 1:
                    raise
                rep.warn(f"skipped {scene.id}: {exc}")
                failed.append(scene.id)
            else:
                summaries.append(summary)
                if describe is not None and not summary.get("skipped"):
                    rep.info(describe(summary))
            advance()
    return summaries, failed


def raise_failed(failed: list[str], total: int) -> None:
    if failed:
        raise InputError(
            f"{len(failed)} of {total} scenes failed ({', '.join(failed)}): their warnings above say why"
        )
