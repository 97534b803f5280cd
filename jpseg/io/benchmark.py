"""ScanNet benchmark label files: one integer (nyu40 id) per line, ``\\n`` line ends, no blank line."""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np

from jpseg.errors import InputError
from jpseg.io.atomic import write_json, write_text
from jpseg.io.layout import PredictionFiles
from jpseg.io.mesh import write_labelled_ply

_ALLOWED = np.zeros(256, dtype=bool)
_ALLOWED[list(b"0123456789+- \t\n")] = True
_ALLOWED_BYTES = bytes(np.flatnonzero(_ALLOWED).tolist())
_LINE = rb"[ \t]*[+-]?[0-9]+[ \t]*"  # what Python's int takes, of the allowed bytes
_LINES = re.compile(_LINE + rb"(?:\n" + _LINE + rb")*")
_INT64_DIGITS = 18  # a run of more digits may overflow int64: checked by Python's int


def parse_labels(data: bytes, path: str | Path = "<bytes>") -> np.ndarray:
    """Parse label-file bytes as the official evaluator does (Python ``int`` on each line of
    ``splitlines``): surrounding blanks, signs and leading zeros are accepted; empty lines, floats and
    other text are errors. Vectorised; returns int64.

    The usual file (lines of one or two digits) is parsed by numpy byte arithmetic; other files are
    checked by C-speed scans (``translate``, ``in``, one regular expression over the whole file) and
    parsed in one call; only an error's line number is searched for."""
    if b"\r" in data:
        data = data.replace(b"\r\n", b"\n").replace(b"\r", b"\n")
    if data.endswith(b"\n"):
        data = data[:-1]
    if not data:
        raise InputError("label file is empty", path)
    values = _parse_short_lines(data)  # the usual file
    if values is not None:
        return values
    if data.translate(None, _ALLOWED_BYTES):  # something is left: a byte no integer line holds
        raw = np.frombuffer(data, dtype=np.uint8)
        bad = int(np.flatnonzero(~_ALLOWED[raw])[0])
        raise InputError(f"line {_line_of(data, bad)} is not an integer", path)
    if data.startswith(b"\n") or b"\n\n" in data:
        blank = 0 if data.startswith(b"\n") else data.find(b"\n\n") + 1
        raise InputError(f"line {_line_of(data, blank)} is empty", path)
    if _LINES.fullmatch(data) is None:  # a sign alone, a sign apart from its digits, two numbers
        line = next(i for i, text in enumerate(data.split(b"\n"), 1) if re.fullmatch(_LINE, text) is None)
        raise InputError(f"line {line} is not an integer", path)
    if re.search(rb"[0-9]{%d}" % (_INT64_DIGITS + 1), data):
        return _parse_long_lines(data, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        return np.fromstring(data, dtype=np.int64, sep="\n")


def _parse_long_lines(data: bytes, path: str | Path) -> np.ndarray:
    """Lines that :data:`_LINES` took, some too long for numpy's unchecked parse: by Python's
    ``int``, refusing what int64 cannot hold as the evaluator's ``np.array(..., dtype=np.int64)`` does."""
    values = [int(text) for text in data.split(b"\n")]
    for line, value in enumerate(values, 1):
        if not -(2**63) <= value < 2**63:
            raise InputError(f"line {line} does not fit a 64-bit integer", path)
    return np.array(values, dtype=np.int64)


def _parse_short_lines(data: bytes) -> np.ndarray | None:
    """``data`` of digits and newlines whose lines are all one or two digits long (every nyu40 id)
    as int64, by byte arithmetic; None when another byte, an empty line or a longer one is found
    (the general parser then decides)."""
    raw = np.frombuffer(data, dtype=np.uint8)
    digit = raw != 10
    value = raw - np.uint8(48)
    if ((value > 9) & digit).any():  # a byte that is neither a digit nor a newline
        return None
    if not (digit[0] and digit[-1]) or (~digit[1:] & ~digit[:-1]).any():  # an empty line
        return None
    if len(raw) > 2 and (digit[2:] & digit[1:-1] & digit[:-2]).any():  # three digits in a row
        return None
    # uint8 throughout (a line's value is at most 99): at a line's last digit, that digit plus ten
    # times the digit before it when the line has two
    value[1:] += value[:-1] * np.uint8(10) * digit[:-1]
    last = np.empty_like(digit)
    last[:-1] = ~digit[1:]
    last[-1] = True
    return np.compress(last, value).astype(np.int64)  # compress: several times faster than value[last]


def _line_of(data: bytes, offset: int) -> int:
    """The 1-based line number of byte ``offset``."""
    return data.count(b"\n", 0, offset) + 1


def read_labels(path: str | Path, num_vertices: int | None = None) -> np.ndarray:
    """Read a benchmark label file; with ``num_vertices``, the line count must match it."""
    path = Path(path)
    if not path.is_file():
        raise InputError("no such label file", path)
    labels = parse_labels(path.read_bytes(), path)
    if num_vertices is not None and labels.size != num_vertices:
        raise InputError(f"{labels.size} labels but the mesh has {num_vertices} vertices", path)
    return labels


def write_labels(path: str | Path, labels: np.ndarray) -> None:
    """Write one integer per line (``\\n``-terminated, no blank line), atomically."""
    labels = np.asarray(labels)
    if labels.ndim != 1 or labels.dtype.kind not in "iu":
        raise ValueError("labels must be a 1-D integer array")
    write_text(path, "\n".join(map(str, labels.tolist())) + "\n" if labels.size else "")


def write_prediction(
    files: PredictionFiles,
    vertices: np.ndarray,
    faces: np.ndarray | None,
    labels: np.ndarray,
    summary: dict | None = None,
    confidence: np.ndarray | None = None,
) -> None:
    """Write one scene's labels as the benchmark ``.txt`` and a labelled PLY, then ``summary`` as
    the JSON that marks the prediction complete. The old JSON goes first, so a run stopped in the
    middle never leaves a complete-looking mix of old and new files."""
    for old in (files.json, files.txt, files.ply):
        old.unlink(missing_ok=True)
    write_labels(files.txt, labels)
    write_labelled_ply(files.ply, vertices, faces, labels, confidence)
    if summary is not None:
        write_json(files.json, summary)
