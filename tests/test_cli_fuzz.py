"""Fuzz target for the image reader: damaged files give ImageFileError and exit 2, never a crash.

Random bytes, truncated PNG / TIFF / PGM / JPEG files and files with flipped bytes are
written to disk and read as the CLI reads them. ``read_image`` either returns a 2-D
(or RGB/RGBA) array or raises :class:`~napari_moire.io.ImageFileError`; when it refuses a
file, the command exits with 2 and an error line, without a traceback.
"""

import io

import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from napari_moire.cli import main
from napari_moire.io import ImageFileError, read_image

tifffile = pytest.importorskip("tifffile")

FUZZ = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture])

_IMAGE = (np.random.default_rng(0).random((24, 32)) * 255).astype(np.uint8)


def _tiff(**options) -> bytes:
    buffer = io.BytesIO()
    tifffile.imwrite(buffer, _IMAGE, **options)
    return buffer.getvalue()


VALID = {
    ".png": iio.imwrite("<bytes>", _IMAGE, extension=".png"),
    ".pgm": iio.imwrite("<bytes>", _IMAGE, extension=".pgm"),
    ".jpg": iio.imwrite("<bytes>", _IMAGE, extension=".jpg"),
    ".tif": _tiff(),
    ".tiff": _tiff(compression="zlib"),
}


def _data_start(ext: str) -> int:
    """Offset of the pixel data of a TIFF: bytes after it hold no header or tag."""
    with tifffile.TiffFile(io.BytesIO(VALID[ext])) as tif:
        return int(min(tif.pages[0].dataoffsets))


def check_file(folder, name: str, data: bytes) -> None:
    path = folder / name
    path.write_bytes(data)
    try:
        image = read_image(path)
    except ImageFileError as error:
        assert str(path) in str(error)
        assert main(["center", str(path)]) == 2
        return
    assert isinstance(image, np.ndarray) and image.size > 0
    assert image.ndim == 2 or (image.ndim == 3 and image.shape[-1] in (3, 4))


def test_the_valid_files_are_read():
    for ext, data in VALID.items():
        image = iio.imread(data, extension=ext)
        assert image.shape == _IMAGE.shape


@FUZZ
@given(data=st.binary(max_size=3000), ext=st.sampled_from([*VALID, ".bmp", ".gif", ".txt", ""]))
def test_random_bytes(tmp_path, data, ext):
    check_file(tmp_path, f"random{ext}", data)


@FUZZ
@given(ext=st.sampled_from(list(VALID)), fraction=st.floats(0.0, 0.999))
def test_truncated_files(tmp_path, ext, fraction):
    data = VALID[ext]
    check_file(tmp_path, f"cut{ext}", data[: int(fraction * len(data))])


@FUZZ
@given(ext=st.sampled_from([".png", ".jpg", ".pgm"]),
       flips=st.lists(st.tuples(st.floats(0, 0.999), st.integers(1, 255)), min_size=1,
                      max_size=8))
def test_flipped_bytes(tmp_path, ext, flips):
    data = bytearray(VALID[ext])
    for where, mask in flips:
        data[int(where * len(data))] ^= mask
    check_file(tmp_path, f"flipped{ext}", bytes(data))


@FUZZ
@given(ext=st.sampled_from([".tif", ".tiff"]),
       flips=st.lists(st.tuples(st.floats(0, 0.999), st.integers(1, 255)), min_size=1,
                      max_size=8))
def test_flipped_tiff_pixel_data(tmp_path, ext, flips):
    # Only the (zlib-compressed, for .tiff) pixel data: a flipped size tag can make a tiny
    # file claim gigapixels, which is a memory test, not a reader test.
    data = bytearray(VALID[ext])
    start = _data_start(ext)
    for where, mask in flips:
        data[start + int(where * (len(data) - start))] ^= mask
    check_file(tmp_path, f"flipped{ext}", bytes(data))


@pytest.mark.parametrize("header", [b"\x89PNG\r\n\x1a\n", b"II*\x00", b"MM\x00*", b"P5\n",
                                    b"\xff\xd8\xff"])
def test_bare_headers(tmp_path, header, capsys):
    check_file(tmp_path, "header.img", header)
    assert main(["center", str(tmp_path / "header.img")]) == 2
    assert "Traceback" not in capsys.readouterr().err
