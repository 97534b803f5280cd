"""Progress reporting passed into library code, so the library stays usable without a terminal."""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from typing import Protocol


class Reporter(Protocol):
    """What a stage may tell its caller: progress of a task, information and warnings."""

    def task(
        self, description: str, total: int | None = None
    ) -> contextlib.AbstractContextManager[Callable[..., None]]:
        """A context manager yielding ``advance(n=1, **fields)`` for one task."""

    def info(self, message: str) -> None: ...

    def warn(self, message: str) -> None: ...


class NullReporter:
    """Reports nothing (the default for library calls)."""

    @contextlib.contextmanager
    def task(self, description: str, total: int | None = None) -> Iterator[Callable[..., None]]:
        yield lambda n=1, **fields: None

    def info(self, message: str) -> None:
        pass

    def warn(self, message: str) -> None:
        pass


NULL = NullReporter()
