"""What a command prints: the consoles (stderr for people, stdout for ``--json`` and asked-for
tables), the progress reporters and JSON output."""

from __future__ import annotations

import contextlib
import json
import math
import sys
from collections.abc import Callable, Iterator
from typing import Any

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
    """What a command reports through: progress and summaries, or (``--quiet``, ``--json``) warnings only."""
    return QuietReporter() if quiet else RichReporter()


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
