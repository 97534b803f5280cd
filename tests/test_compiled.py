"""Compiled kernels: cached on disk where numba can, compiled per process (with a warning) where not."""

from __future__ import annotations

import pytest

from jpseg.compiled import kernel


def test_a_kernel_numba_cannot_cache_still_compiles_with_a_warning():
    namespace: dict = {}
    exec("def add_one(x):\n    return x + 1\n", namespace)  # no source file: numba finds no cache folder
    with pytest.warns(UserWarning, match="compiling add_one in every process"):
        add_one = kernel()(namespace["add_one"])
    assert add_one(41) == 42


def test_a_kernel_from_a_module_is_cached():
    def twice(x):
        return 2 * x

    compiled = kernel()(twice)
    assert compiled(21) == 42
    assert type(compiled._cache).__name__ == "FunctionCache"  # (numba's; uncached it is a NullCache)
