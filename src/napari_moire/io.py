"""Reading image files: one reader for the command line and the gallery folders.

:func:`read_image` reads one 2-D image (gray, RGB or RGBA) from PNG, TIFF, PGM,
JPEG and the other formats imageio knows, and refuses everything else with an
:class:`ImageFileError` that names the file and says what to do: a missing file, a
symbolic-link loop, an empty or damaged file, a stack, a multi-page TIFF without a
page chosen, or an image larger than :data:`MAX_PIXELS` (checked in the file's header,
before any pixel is decoded).
"""

from __future__ import annotations

import errno
import os
import warnings
from pathlib import Path

import numpy as np

from ._validate import check_int

__all__ = ["ImageFileError", "MAX_PIXELS", "read_image", "shown_path"]

#: Most pixels an image file may hold: Pillow's decompression-bomb limit (twice
#: ``PIL.Image.MAX_IMAGE_PIXELS``), applied to every format, TIFF included, so that a
#: small file claiming gigapixels is refused from its header instead of filling memory.
MAX_PIXELS = 2 * 89_478_485

_TIFF_MAGIC = (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+")


class ImageFileError(ValueError):
    """A file that is not one readable 2-D image; the message names the file and why."""


def shown_path(path) -> str:
    """`path` as text for a one-line message: quoted (repr) if it holds a newline or
    another unprintable character, as it is otherwise."""
    text = os.fspath(path)
    return text if text.isprintable() else repr(text)


def _check_file(path: Path, name: str) -> None:
    try:
        status = path.stat()
    except FileNotFoundError:
        if path.is_symlink():
            raise ImageFileError(f"{name}: a symbolic link to a missing file") from None
        raise ImageFileError(f"{name}: no such file") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise ImageFileError(
                f"{name}: a symbolic link loop (the link leads back to itself); point it at "
                "an image file") from None
        raise ImageFileError(f"{name}: cannot open it ({exc.strerror or exc})") from None
    if path.is_dir():
        raise ImageFileError(f"{name}: not a file")
    if not path.is_file():
        raise ImageFileError(f"{name}: not a regular file")
    if status.st_size == 0:
        raise ImageFileError(f"{name}: the file is empty (0 bytes)")
    if not os.access(path, os.R_OK):
        raise ImageFileError(f"{name}: permission denied (the file is not readable)")


def _too_large(name: str, rows: int | None = None, cols: int | None = None) -> ImageFileError:
    size = f"is {rows}x{cols} px ({rows * cols:,} pixels)," if rows else "holds"
    return ImageFileError(
        f"{name}: the image {size} more than the {MAX_PIXELS:,} pixels this reader "
        "decodes (a guard against decompression bombs); crop or downscale it first"
    )


def _unreadable(name: str, exc: Exception) -> ImageFileError:
    detail = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
    if "Could not find a backend" in detail:  # imageio's words for "unknown contents"
        detail = "no image reader recognises its contents"
    return ImageFileError(
        f"{name}: cannot read it as an image; is it damaged, or not an image file? ({detail})"
    )


def _read_tiff(path: Path, name: str, page: int | None) -> np.ndarray:
    """One page of a TIFF; colour samples stored as separate planes come last."""
    import tifffile

    with tifffile.TiffFile(path) as tif:
        pages = tif.pages
        if len(pages) > 1 and page is None:
            raise ImageFileError(
                f"{name}: holds {len(pages)} pages (images); choose one with --page N "
                f"(page=N in Python), N from 0 to {len(pages) - 1}"
            )
        k = 0 if page is None else page
        if k >= len(pages):
            raise ImageFileError(
                f"{name}: has {len(pages)} page{'s' if len(pages) > 1 else ''}, so page {k} "
                f"does not exist (pages count from 0)"
            )
        image_page = pages[k]
        rows, cols = int(image_page.imagelength), int(image_page.imagewidth)
        if rows * cols * max(1, int(getattr(image_page, "imagedepth", 1))) > MAX_PIXELS:
            raise _too_large(name, rows, cols)
        image = np.asarray(image_page.asarray())
        if image.ndim == 3 and image_page.axes.startswith("S"):
            image = np.moveaxis(image, 0, -1)  # separate colour planes: RGB(A) last
        return image


def _check_header_size(path: Path, name: str) -> None:
    """Refuse an image Pillow can open whose header claims more than MAX_PIXELS."""
    from PIL import Image

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as opened:
                cols, rows = opened.size
    except Image.DecompressionBombError:  # Pillow's own check at the same limit
        raise _too_large(name) from None
    except Exception:  # not for Pillow: imageio may still read it, or say why not
        return
    if rows * cols > MAX_PIXELS:
        raise _too_large(name, rows, cols)


def _decode(path: Path, name: str, page: int | None) -> np.ndarray:
    with open(path, "rb") as file:
        is_tiff = file.read(4) in _TIFF_MAGIC
    try:
        if is_tiff:
            return _read_tiff(path, name, page)
        if page not in (None, 0):
            raise ImageFileError(f"{name}: holds one image; --page (page=) is for multi-page "
                                 "TIFF files")
        _check_header_size(path, name)
        import imageio.v3 as iio

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # Pillow's bomb warning: the size is checked
            return np.asarray(iio.imread(path))
    except ImageFileError:
        raise
    except MemoryError:
        raise ImageFileError(f"{name}: not enough memory to decode it; crop or downscale "
                             "it first") from None
    except Exception as exc:  # decoders raise many types for damaged files
        raise _unreadable(name, exc) from None


def read_image(path, page: int | None = None) -> np.ndarray:
    """Read one 2-D image file (PNG, TIFF, PGM, JPEG, ...); RGB(A) stays RGB(A).

    Parameters
    ----------
    path : str or path-like
    page : int, optional
        The page (counted from 0) of a multi-page TIFF; required for one.

    Returns
    -------
    ndarray
        2-D, or 3-D with 3 or 4 colour channels last. Gray + alpha images (two
        channels) give their gray channel; a TIFF with separate colour planes gives
        RGB(A).

    Raises
    ------
    ImageFileError
        (a ``ValueError``) when the file is not one decodable 2-D image of at most
        :data:`MAX_PIXELS` pixels, with the reason.

    Examples
    --------
    >>> import tempfile, imageio.v3 as iio
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     iio.imwrite(f"{folder}/gray.png", np.zeros((4, 6), np.uint8))
    ...     read_image(f"{folder}/gray.png").shape
    (4, 6)
    """
    path = Path(path)
    name = shown_path(path)
    if page is not None:
        page = check_int(page, "page", minimum=0)
    _check_file(path, name)
    image = _decode(path, name, page)
    if image.dtype == object or image.size == 0:
        raise ImageFileError(f"{name}: not an image with pixel data")
    if image.ndim == 3 and image.shape[-1] == 2:  # gray + alpha
        image = image[..., 0]
    if image.ndim == 3 and image.shape[-1] not in (3, 4):
        raise ImageFileError(f"{name}: holds a stack of shape {image.shape}; pass one 2-D image")
    if image.ndim not in (2, 3):
        raise ImageFileError(f"{name}: expected a 2-D image, got shape {image.shape}")
    return image
