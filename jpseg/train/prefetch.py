"""The next training batch, cut in a background thread while the current one computes."""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any


class Prefetcher:
    """``get(i)`` returns ``fn(i)`` and starts ``fn(i + 1)`` (below ``stop``) in a background thread,
    so the next batch is cut while the caller computes on this one (numpy, scipy and torch release
    the GIL). ``fn`` must depend on ``i`` alone: then results cannot depend on timing. An index
    that was not prepared ahead is computed in place, after the pending one has finished (``fn``
    never runs twice at once)."""

    def __init__(self, fn: Callable[[int], Any], stop: int):
        self.fn, self.stop = fn, stop
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="jpseg-prefetch")
        self._pending: tuple[int, Future] | None = None

    def get(self, i: int) -> Any:
        pending, self._pending = self._pending, None
        out = pending[1].result() if pending is not None else None
        if pending is None or pending[0] != i:
            out = self.fn(i)
        if i + 1 < self.stop:
            self._pending = (i + 1, self._pool.submit(self.fn, i + 1))
        return out

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Prefetcher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
