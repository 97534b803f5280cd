"""Process memory settings for training: keep freed memory for reuse.

glibc's malloc serves large blocks (a training step's activations: tens to hundreds of MB each)
with fresh ``mmap`` pages and returns them to the kernel on free, so every step pays the page
faults of zeroing its whole working set again (of the order of 10⁵ faults a ``lite`` step).
:func:`keep_freed_memory` makes malloc take those blocks
from its heap and keep freed memory there: later steps reuse it with no faults. Peak memory is
about the same (one step's working set stays reserved). A no-op where the C library is not glibc,
or with the environment variable ``JPSEG_MALLOC=default``.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

_M_TRIM_THRESHOLD = -1
_M_MMAP_MAX = -4
_done = False


def keep_freed_memory() -> bool:
    """Switch malloc's mmap use off and its heap trimming down to a minimum (once per process);
    True where that applied (Linux with glibc)."""
    global _done
    if _done or not sys.platform.startswith("linux") or os.environ.get("JPSEG_MALLOC") == "default":
        return _done
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    _done = bool(mallopt(_M_MMAP_MAX, 0)) and bool(mallopt(_M_TRIM_THRESHOLD, 2**31 - 1))
    return _done
