"""Benchmark .txt files: parsed like the official evaluator, written in its format."""

from __future__ import annotations

import numpy as np
import pytest

from jpseg.errors import InputError
from jpseg.io.benchmark import parse_labels, read_labels, write_labels


def test_round_trip(tmp_path):
    labels = np.array([1, 40, 0, 39, 5, 1000, -1])
    write_labels(tmp_path / "a.txt", labels)
    assert (tmp_path / "a.txt").read_bytes() == b"1\n40\n0\n39\n5\n1000\n-1\n"
    assert np.array_equal(read_labels(tmp_path / "a.txt", 7), labels)


@pytest.mark.parametrize(
    "data, expected",
    [
        (b"1\r\n2\r\n", [1, 2]),
        (b" 3 \n+4\n007\n", [3, 4, 7]),
        (b"5", [5]),
        (b"-2\n\t6\n", [-2, 6]),
        (b"1\r2", [1, 2]),
        (b"9223372036854775807\n-09223372036854775808\n", [2**63 - 1, -(2**63)]),  # int64's ends
    ],
)
def test_python_int_rules(data, expected):
    assert parse_labels(data).tolist() == expected


@pytest.mark.parametrize(
    "data, message",
    [
        (b"1\n\n2\n", "line 2 is empty"),
        (b"1\n5.0\n", "line 2 is not an integer"),
        (b"1e3\n", "line 1 is not"),
        (b"\n", "empty"),
        (b"", "empty"),
        (b"1 2\n", "line 1 is not"),
        (b"7\n1-2\n", "line 2 is not"),
        (b"x\n", "line 1"),
        (b"3\n+\n", "line 2 is not"),
        (b"- 5\n", "line 1 is not"),
        (b"4\n+ 2", "line 2 is not"),
        (b"-\n", "line 1 is not"),
        (b"1\n99999999999999999999\n", "line 2 does not fit"),
        (b"-9223372036854775809", "line 1 does not fit"),
    ],
)
def test_rejects_what_the_evaluator_rejects(data, message):
    with pytest.raises(InputError, match=message):
        parse_labels(data, "f.txt")


def test_wrong_line_count(tmp_path):
    write_labels(tmp_path / "a.txt", np.arange(5))
    with pytest.raises(InputError, match="5 labels but the mesh has 6 vertices"):
        read_labels(tmp_path / "a.txt", 6)


def test_outputs_get_the_usual_permissions(tmp_path):
    import os

    old = os.umask(0o022)
    try:
        write_labels(tmp_path / "a.txt", np.arange(3))
    finally:
        os.umask(old)
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]  # no temporary file left


def test_an_output_path_that_cannot_be_a_file_is_named_not_its_temporary(tmp_path):
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("kept")
    for target, message in [
        (tmp_path / "adir", "is a folder, not a file"),
        (tmp_path / "afile" / "x.txt", "cannot make its folder: a file is in the way"),
    ]:
        with pytest.raises(InputError, match=f"^{target}: {message}"):
            write_labels(target, np.arange(3))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile"] and not any(
        (tmp_path / "adir").iterdir()
    )
    assert (tmp_path / "afile").read_text() == "kept"


def test_error_lines_are_found_by_the_byte_scans():
    for data, message in [
        (b"1\n2\n\n3\n", "line 3 is empty"),
        (b"\n1\n", "line 1 is empty"),
        (b"1\r\n2\r\nx\r\n", "line 3 is not an integer"),
        (b"1\n2.5\n", "line 2 is not an integer"),
    ]:
        with pytest.raises(InputError, match=message):
            parse_labels(data)
    assert parse_labels(b" 7\r\n+3\n010").tolist() == [7, 3, 10]


@pytest.mark.parametrize("high", [10, 41, 100, 1000])  # 1000: some lines of 3 digits (the general parser)
def test_digit_files_parse_as_python_int(high):
    rng = np.random.default_rng(high)
    lines = [str(v) for v in rng.integers(0, high, 5000)] + ["07", "00", "9"]  # leading zeros, 1-digit end
    data = "\n".join(lines).encode()
    for text in (data, data + b"\n"):
        assert parse_labels(text).tolist() == [int(x) for x in lines]
    assert parse_labels(b"3").tolist() == [3] and parse_labels(b"12\n").tolist() == [12]
