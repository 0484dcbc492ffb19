"""Galleries: image folders read in natural order, and stacks or lists of images."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

__all__ = ["IMAGE_SUFFIXES", "image_files", "read_images"]

#: Image file name endings :func:`read_images` reads.
IMAGE_SUFFIXES = (".pgm", ".pbm", ".ppm", ".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")


def _natural_key(text: str):
    return [int(part) if part.isdigit() else part.lower() for part in re.split(r"(\d+)", text)]


def image_files(folder) -> list:
    """The image files under `folder` (recursively), in natural order of their relative paths.

    Natural order sorts ``s2`` before ``s10``. File name endings: ``IMAGE_SUFFIXES``.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     for name in ("s10.png", "s2.pgm", "notes.txt"):
    ...         _ = (Path(folder) / name).write_bytes(b"")
    ...     [p.name for p in image_files(folder)]
    ['s2.pgm', 's10.png']
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"{folder} is not a folder; pass a folder of image files")
    files = sorted((p for p in folder.rglob("*")
                    if p.is_file() and p.suffix.lower() in IMAGE_SUFFIXES),
                   key=lambda p: _natural_key(p.relative_to(folder).as_posix()))
    if not files:
        raise ValueError(
            f"{folder} holds no image files ({', '.join(IMAGE_SUFFIXES)}); check the path"
        )
    return files


def read_images(folder) -> tuple[list, tuple]:
    """Read every image file under `folder` (see :func:`image_files`).

    Parameters
    ----------
    folder : str or Path
        A folder of PGM, PNG, TIFF, JPEG or BMP files (sub-folders too, e.g. one
        per person).

    Returns
    -------
    images : list of ndarray
    names : tuple of str
        Each file's path relative to `folder`, with ``/`` separators.

    Examples
    --------
    >>> import tempfile, imageio.v3 as iio
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     for k in (10, 2):
    ...         iio.imwrite(f"{folder}/face{k}.png", np.full((8, 8), k, np.uint8))
    ...     images, names = read_images(folder)
    >>> names, images[0].shape
    (('face2.png', 'face10.png'), (8, 8))
    """
    from ..io import read_image

    folder = Path(folder)
    files = image_files(folder)
    return [read_image(path) for path in files], tuple(p.relative_to(folder).as_posix()
                                                         for p in files)


def as_collection(images, name: str) -> tuple[list, tuple]:
    """A gallery (or probe set) as a list of images and their names."""
    if isinstance(images, (str, Path)):
        return read_images(images)
    if isinstance(images, (list, tuple)):
        items = list(images)
    elif hasattr(images, "__array__"):
        arr = np.asarray(images)
        if arr.ndim not in (3, 4):
            raise ValueError(
                f"{name} as an array must be a stack (images, rows, cols) or "
                f"(images, rows, cols, channels), got shape {arr.shape}; for one image "
                "use match, or wrap it in a list"
            )
        items = list(arr)
    else:
        raise TypeError(
            f"{name} must be a stack of images, a list of images or a folder path, "
            f"got {type(images).__name__}"
        )
    if not items:
        raise ValueError(f"{name} is empty; pass at least one image")
    return items, tuple(str(k) for k in range(len(items)))


