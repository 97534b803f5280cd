"""Atomic file writes: write to a temporary name beside the target, then rename into place."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from jpseg.errors import InputError


@contextlib.contextmanager
def atomic_path(target: str | Path) -> Iterator[Path]:
    """Yield a temporary path in the target's folder; on success rename it to ``target``.

    On an exception (or an interrupt) the temporary file is removed and ``target`` is untouched.
    The temporary name keeps the target's suffix so that writers that pick a format by suffix work.
    """
    target = Path(target)
    if target.is_dir():
        raise InputError("is a folder, not a file: cannot write a file there", target)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
        )
    except (FileExistsError, NotADirectoryError):
        raise InputError("cannot make its folder: a file is in the way", target) from None
    except OSError as exc:  # the temporary file's name would say nothing to the user
        raise InputError(f"cannot write there ({exc.strerror or exc})", target) from None
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp makes 0600, as does a writer that makes the file anew (safetensors): outputs get the
        # usual permissions
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_bytes(target: str | Path, data: bytes) -> None:
    """Write ``data`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_text(target: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8, newlines as given) to ``target`` atomically."""
    write_bytes(target, text.encode("utf-8"))


def write_json(target: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON to ``target`` atomically."""
    write_text(target, json.dumps(obj, indent=2, sort_keys=False) + "\n")


def write_npy(target: str | Path, array: np.ndarray) -> None:
    """Write a ``.npy`` array to ``target`` atomically."""
    with atomic_path(target) as tmp, open(tmp, "wb") as fh:
        np.save(fh, array, allow_pickle=False)


@contextlib.contextmanager
def npy_rows(
    target: str | Path, shape: tuple[int, ...], dtype: np.dtype | type
) -> Iterator[Callable[[int, np.ndarray], None]]:
    """Write a ``.npy`` array of ``shape`` range of rows by range, atomically: yields
    ``write(start, rows)``, which puts ``rows`` at rows ``start:start + len(rows)``; the file
    (as :func:`write_npy` would write the whole array) is renamed into place when the block ends,
    and refused if a row was left unwritten."""
    dtype = np.dtype(dtype)
    row_bytes = dtype.itemsize * int(np.prod(shape[1:], dtype=np.int64))
    written = np.zeros(shape[0], bool)
    with atomic_path(target) as tmp, open(tmp, "wb") as fh:
        header = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": tuple(shape)}
        np.lib.format.write_array_header_1_0(fh, header)
        base = fh.tell()
        fh.truncate(base + row_bytes * shape[0])

        def write(start: int, rows: np.ndarray) -> None:
            rows = np.ascontiguousarray(rows, dtype)
            if rows.shape[1:] != tuple(shape[1:]) or not 0 <= start <= shape[0] - len(rows):
                raise ValueError(f"rows {start}:{start + len(rows)} of {rows.shape} do not fit {shape}")
            fh.seek(base + start * row_bytes)
            fh.write(rows.reshape(-1).view(np.uint8))  # (no copy)
            written[start : start + len(rows)] = True

        yield write
        if not written.all():
            raise ValueError(f"{target}: rows {np.flatnonzero(~written)[0]}... were never written")


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file: equal once resolved, or (both existing) the same inode."""
    a, b = Path(a), Path(b)
    if a.resolve() == b.resolve():
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist
        return False
