"""Options, output and progress shared by every subcommand."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import sys
from collections.abc import Callable, Iterator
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

from jpseg.progress import NULL, Reporter

#: Where human-readable output goes (stdout stays free for ``--json``).
console = Console(stderr=True, highlight=False)
#: Primary output of a command (tables the user asked for).
stdout_console = Console(highlight=False)


class RichReporter:
    """A Reporter that draws rich progress bars on stderr."""

    def __init__(self) -> None:
        self._progress: Progress | None = None

    @contextlib.contextmanager
    def task(self, description: str, total: int | None = None) -> Iterator[Callable[..., None]]:
        progress = Progress(
            TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
            TimeRemainingColumn(), TextColumn("{task.fields[status]}"), console=console, transient=True,
            disable=not console.is_terminal,
        )  # fmt: skip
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


def training_scenes(val_split_help: str) -> Callable[[Callable], Callable]:
    """SCENES, ``--split``, ``--val``, ``--val-split`` and ``--data-root`` of the training commands."""
    options = [
        click.argument("scenes", nargs=-1),
        click.option("--split", help="Train on this split of --data-root [train, when no SCENES are given]."),
        click.option(
            "--val", "val_paths", multiple=True, help="A validation scene (folder or mesh); repeatable."
        ),
        click.option("--val-split", help=val_split_help),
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
    return [w, h]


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
