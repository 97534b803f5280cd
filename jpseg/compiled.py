"""jpseg's compiled kernels: numba's ``njit`` (no GIL held), cached on disk where a cache folder is
writable."""

from __future__ import annotations

import warnings
from collections.abc import Callable

from numba import njit


def kernel(**options: object) -> Callable[[Callable], Callable]:
    """``@kernel(...)``: ``njit(cache=True, nogil=True, **options)``. Where numba finds no writable
    cache folder (beside the code, the user's cache or ``NUMBA_CACHE_DIR``), it refuses to cache at
    import; the kernel is then compiled in each process instead, with a warning."""

    def wrap(fn: Callable) -> Callable:
        try:
            return njit(cache=True, nogil=True, **options)(fn)
        except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available"
            warnings.warn(
                f"{exc}: compiling {fn.__name__} in every process (set NUMBA_CACHE_DIR)", stacklevel=2
            )
            return njit(nogil=True, **options)(fn)

    return wrap
