"""The compiled loops (numba), imported on first use.

Loading numba costs a noticeable part of a second that ``import napari_moire``
(and the CLI's ``--help``) need not pay, so the ``_kernels`` modules are imported
by :func:`kernels` when a computation first needs them.
"""

from __future__ import annotations

from functools import cache
from importlib import import_module

__all__ = ["kernels"]


@cache
def kernels(package: str):
    """The ``_kernels`` module of `package` (``napari_moire`` or a subpackage)."""
    return import_module("._kernels", package)
