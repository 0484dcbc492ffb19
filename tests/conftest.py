"""Fixtures shared by the core-library tests (widget fixtures live in tests/_qt/)."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def unchanged():
    """``with unchanged(a, b): f(a, b)`` fails if f changed the arrays' values or flags.

    The arrays are also made read-only for the call, so a function that writes into
    its input fails loudly instead of silently.
    """

    @contextmanager
    def check(*arrays):
        before = []
        for a in arrays:
            before.append((a.copy(), a.dtype, a.shape, a.strides, a.flags.writeable))
            a.flags.writeable = False
        try:
            yield
        finally:
            for a, (_, _, _, _, writeable) in zip(arrays, before, strict=True):
                a.flags.writeable = writeable
        for a, (copy, dtype, shape, strides, writeable) in zip(arrays, before, strict=True):
            assert a.dtype == dtype and a.shape == shape and a.strides == strides
            assert a.flags.writeable == writeable
            np.testing.assert_array_equal(a, copy)

    return check
