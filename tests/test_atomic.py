"""Atomic writes: a .npy written range by range is the file np.save writes, or no file at all."""

from __future__ import annotations

import numpy as np
import pytest

from jpseg.io.atomic import npy_rows, write_npy


@pytest.mark.parametrize("shape,dtype", [((1000, 7), np.float16), ((33,), np.int32), ((0, 4), np.float32)])
def test_rows_written_out_of_order_give_np_saves_bytes(tmp_path, shape, dtype) -> None:
    array = (np.arange(np.prod(shape)).reshape(shape) % 251).astype(dtype)
    write_npy(tmp_path / "whole.npy", array)
    with npy_rows(tmp_path / "rows.npy", shape, dtype) as write:
        cut = shape[0] * 2 // 3
        write(cut, array[cut:])
        write(0, array[:cut])
    assert (tmp_path / "rows.npy").read_bytes() == (tmp_path / "whole.npy").read_bytes()


def test_a_row_left_unwritten_or_out_of_range_leaves_no_file(tmp_path) -> None:
    target = tmp_path / "rows.npy"
    with pytest.raises(ValueError, match="never written"), npy_rows(target, (10, 2), np.float32) as write:
        write(0, np.ones((9, 2)))
    with pytest.raises(ValueError, match="do not fit"), npy_rows(target, (10, 2), np.float32) as write:
        write(5, np.ones((6, 2)))
    assert list(tmp_path.iterdir()) == []


def test_outputs_get_the_umasks_permissions_even_from_a_writer_that_makes_the_file_anew(tmp_path) -> None:
    """safetensors writes a file of its own in place of the temporary one: weights came out 0600."""
    import os
    import stat

    import torch

    from jpseg.weights import save_weights

    old = os.umask(0o022)
    try:
        save_weights(tmp_path / "w.safetensors", {"x": torch.zeros(2)}, "points", {})
        write_npy(tmp_path / "a.npy", np.zeros(3))
    finally:
        os.umask(old)
    for name in ("w.safetensors", "a.npy"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == 0o644
