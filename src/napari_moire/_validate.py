"""Input checks shared by every public function.

Each check raises ``TypeError`` for the wrong kind of input and ``ValueError``
for the right kind with impossible values, with a message that says what to do.
"""

from __future__ import annotations

import functools
import inspect
import numbers
from decimal import Decimal

import numpy as np

__all__ = [
    "as_gray_image",
    "as_dot_image",
    "check_same_shape",
    "check_positive",
    "check_fraction",
    "check_angle",
    "check_int",
    "check_real",
    "check_flag",
    "check_shape",
    "check_sparse",
    "check_work_size",
    "check_options",
    "check_average",
    "check_bin_size",
    "check_blob_scale",
    "check_center_inside",
    "check_tile",
    "check_unmasked",
    "check_upsample",
    "image_extent",
    "as_point",
    "as_points",
    "slice_by_slice",
    "MAX_DOT_FRACTION",
    "MAX_MAGNITUDE",
    "MAX_WORK_CELLS",
    "MAX_TILE",
    "MAX_UPSAMPLE",
]

#: Gray values beyond this magnitude (or nonzero images whose largest magnitude is
#: below its inverse) are scaled by a power of two into [1, 2) by :func:`as_gray_image`:
#: squares of gradients (Harris) and 3x3 Laplacians of them stay far from float64's
#: overflow and underflow, and the scaling is exact, so ordinary images are untouched.
MAX_MAGNITUDE = 2.0**32

#: Largest tile side of a disparity map, px: the coarse search tries a slant per
#: 4 / tile of disparity gradient, so larger tiles only cost time (one disparity
#: per region is what `labels` gives).
MAX_TILE = 1024

#: Largest factor of the finer dot grid of the dense-map step (2 is plenty).
MAX_UPSAMPLE = 4

#: Largest fraction of dot pixels in an image given to ring detection. Dots must be
#: the minority: at half coverage and above the Glass pattern has no contrast left
#: (on 128² random dots at 5°, find_ring_centers finds the rings up to 35 % dots and
#: measure_disparity up to 20 % per image: benchmarks/study_doc_claims.py), and the dot-pair search,
#: which grows with the square of the density, only costs time and memory.
MAX_DOT_FRACTION = 0.5

#: Most cells that a parameter may make a working array (an accumulator) have:
#: 512 MiB of float64, far above what the defaults use (a few hundred cells a side).
MAX_WORK_CELLS = 2**26


def _as_real_array(image, name: str) -> np.ndarray:
    if isinstance(image, (str, bytes)) or image is None:
        raise TypeError(f"{name} must be an image array, got {type(image).__name__}")
    check_unmasked(image, name)
    try:
        arr = np.asarray(image)
    except (TypeError, ValueError) as exc:
        raise TypeError(
            f"{name} must be an image array (rows of equal length), could not make one: {exc}"
        ) from None
    if arr.dtype == object or not (
        np.issubdtype(arr.dtype, np.number) or arr.dtype == bool
    ):
        raise TypeError(
            f"{name} must hold real numbers or booleans, got dtype {arr.dtype}"
        )
    if np.issubdtype(arr.dtype, np.complexfloating):
        raise TypeError(
            f"{name} is complex ({arr.dtype}); pass its magnitude (np.abs) or real part"
        )
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape}); pass a non-empty image")
    if np.issubdtype(arr.dtype, np.floating) and not np.isfinite(arr).all():
        raise ValueError(
            f"{name} contains NaN or infinite values; fill or crop them first "
            "(e.g. np.nan_to_num)"
        )
    return arr


def check_unmasked(image, name: str):
    """`image` itself, unless it is a masked array with masked pixels: those are refused.

    Every function reads the pixel values only, so a mask would be ignored silently.
    """
    if isinstance(image, np.ma.MaskedArray) and np.ma.count_masked(image):
        raise ValueError(
            f"{name} is a masked array with {np.ma.count_masked(image)} masked pixels, and "
            "masks are not used: fill them (image.filled(0)) or crop them away; to measure "
            "parts of an image on their own, pass a label image (labels=)"
        )
    return image


def as_gray_image(image, name: str = "image", min_size: int = 1,
                  rescale: bool = True) -> np.ndarray:
    """Return a 2-D float64 copy of `image`; RGB(A) (last axis 3 or 4) goes to gray.

    With `rescale`, extreme magnitudes are scaled by a power of two (see
    ``MAX_MAGNITUDE``); comparisons in the images' own units (SAD) pass False.
    """
    arr = _as_real_array(image, name)
    if arr.ndim == 3 and arr.shape[-1] in (3, 4):
        rgb = arr[..., :3].astype(np.float64)
        arr = rgb @ np.array([0.2125, 0.7154, 0.0721])
    if arr.ndim == 3 and arr.shape[-1] == 2:
        raise ValueError(
            f"{name} has shape {arr.shape}: two channels (gray + alpha?) are not an image; "
            f"pass the gray channel, {name}[..., 0]"
        )
    if arr.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D image (or RGB/RGBA with 3/4 channels last), "
            f"got shape {arr.shape}; pass one slice of a stack at a time"
        )
    if min(arr.shape) < min_size:
        raise ValueError(
            f"{name} is {arr.shape[0]}x{arr.shape[1]} px; at least "
            f"{min_size}x{min_size} px is needed"
        )
    gray = np.array(arr, dtype=np.float64)
    peak = max(float(gray.max()), -float(gray.min()))  # |gray|.max() without its copy
    if rescale and (peak > MAX_MAGNITUDE or 0 < peak < 1 / MAX_MAGNITUDE):
        gray = np.ldexp(gray, -int(np.frexp(peak)[1]) + 1)  # exact: a power of two
    return gray


def as_dot_image(image, name: str = "dots", min_size: int = 1) -> np.ndarray:
    """Return a 2-D bool copy of a dot image (bool, or numbers that are all 0 or 1)."""
    arr = _as_real_array(image, name)
    if arr.ndim != 2:
        raise ValueError(
            f"{name} must be a 2-D dot image, got shape {arr.shape}; "
            "pass one slice of a stack at a time"
        )
    if min(arr.shape) < min_size:
        raise ValueError(
            f"{name} is {arr.shape[0]}x{arr.shape[1]} px; at least "
            f"{min_size}x{min_size} px is needed"
        )
    if arr.dtype != bool:
        values = np.unique(arr)
        if not np.isin(values, (0, 1)).all():
            raise ValueError(
                f"{name} is not a dot image (it holds values other than 0 and 1, "
                f"e.g. {values[~np.isin(values, (0, 1))][0]}); convert gray images with "
                "napari_moire.to_dots first, or pass `image > 0` if it is a 0/255 dot image"
            )
    return arr != 0  # a new array


def check_same_shape(a: np.ndarray, b: np.ndarray, names=("a", "b")) -> None:
    if a.shape != b.shape:
        raise ValueError(
            f"{names[0]} {a.shape} and {names[1]} {b.shape} must have the same shape; "
            "crop or resize one of them"
        )


def check_real(value, name: str) -> float:
    """`value` as a finite float (Python or numpy real scalar, or a 0-d array)."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def image_extent(image) -> tuple[int, int] | None:
    """(rows, cols) of an image (RGB(A) last axis ignored) without reading its pixels;
    None when `image` is not shaped like one (its own checks then say why)."""
    try:
        return _extent(np.shape(image))
    except (TypeError, ValueError):
        return None


def _extent(shape) -> tuple[int, int] | None:
    shape = tuple(shape)
    if len(shape) == 2 or (len(shape) == 3 and shape[-1] in (3, 4)):
        return int(shape[0]), int(shape[1])
    return None


def check_average(average, shape) -> int:
    """`average` (a mean-filter side, px) as an int, at most a quarter of the image (or 3).

    A wider mean filter blurs the dots away and leaves the image's edges (where the
    filter is padded) to decide where the dots are: on a 128 x 128 pair with d = +3,
    at 127 and 255 px another disparity pairs 68-100 % as many dots
    (benchmarks/study_doc_claims.py).
    """
    average = check_int(average, "average", minimum=0)
    extent = _extent(shape)
    if extent is not None and average > max(3, min(extent) // 4):
        raise ValueError(
            f"average ({average} px) must be at most a quarter of the image's shorter side "
            f"({max(3, min(extent) // 4)} px for {extent[0]}x{extent[1]}): a wider mean "
            "filter blurs the dots away; the paper uses 3"
        )
    return average


def check_tile(tile, extent=None) -> int:
    """`tile` (a disparity-map tile side, px) as an int from 8 to MAX_TILE that fits in
    images of `extent` (rows, cols) when given."""
    tile = check_int(tile, "tile", minimum=8)
    if extent is not None and min(extent) < 8:
        raise ValueError(
            f"the images are {extent[0]}x{extent[1]} px: too small for a disparity map, "
            "which needs at least one tile of 8x8 px"
        )
    if extent is not None and tile > min(extent):
        raise ValueError(
            f"tile ({tile} px) is larger than the images ({extent[0]}x{extent[1]}): no tile "
            f"would fit; use a tile of at most {min(extent)} px (the default is 48)"
        )
    if tile > MAX_TILE:
        raise ValueError(
            f"tile must be at most {MAX_TILE} px, got {tile}; for one disparity per region "
            "pass labels= instead"
        )
    return tile


def check_blob_scale(sigma, name: str, extent: int, within: str) -> float:
    """`sigma` (a blob scale, px) as a float > 0, at most a quarter of `extent` px (or 2)."""
    sigma = check_positive(sigma, name)
    if sigma > max(extent / 4, 2.0):
        raise ValueError(
            f"{name} ({sigma:g} px) must be at most a quarter of {within} "
            f"({max(extent / 4, 2.0):g} px): a blob that large fills it"
        )
    return sigma


def check_upsample(upsample) -> int:
    """`upsample` as an int from 1 to MAX_UPSAMPLE."""
    upsample = check_int(upsample, "upsample", minimum=1)
    if upsample > MAX_UPSAMPLE:
        raise ValueError(f"upsample must be 1 to {MAX_UPSAMPLE} (2 is plenty), got {upsample}")
    return upsample


def check_bin_size(bin_size, smoothing: int) -> int:
    """`bin_size` (accumulator cell side, px) as an int from 1 to twice `smoothing`.

    A detected peak is refined on the dots only within 2 x `smoothing` of it; a
    coarser cell leaves the true centre out of reach: with bins of 64 or 128 px on a
    128 x 128 Moiré the best centre pairs no more dots than chance.
    """
    bin_size = check_int(bin_size, "bin_size", minimum=1)
    if bin_size > 2 * smoothing:
        raise ValueError(
            f"bin_size ({bin_size} px) must be at most twice smoothing ({2 * smoothing} px): "
            "coarser cells put the peak beyond the reach of the refinement"
        )
    return bin_size


def check_center_inside(center, shape, name: str = "center") -> np.ndarray:
    """`center` as a (row, col) point that lies inside an image of `shape`."""
    point = as_point(center, name)
    rows, cols = (int(n) for n in shape[:2])
    if not (-0.5 <= point[0] <= rows - 0.5 and -0.5 <= point[1] <= cols - 0.5):
        raise ValueError(
            f"{name} ({point[0]:g}, {point[1]:g}) lies outside the {rows}x{cols} image; the "
            "rings form around the rotation centre, so it must lie in the image (the "
            "default is the image centre)"
        )
    return point


def check_flag(value, name: str) -> bool:
    """`value` as a bool; only True/False (or numpy bools) are accepted, not "no" or 2."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise TypeError(f"{name} must be True or False, got {value!r}")


def check_shape(shape, name: str = "shape", ndims=(2,)) -> tuple[int, ...]:
    """`shape` as a tuple of positive ints with one of the lengths `ndims`."""
    described = " or ".join(("(rows, cols)", "(slices, rows, cols)")[n - 2] for n in ndims)
    if isinstance(shape, (str, bytes)) or not np.iterable(shape):
        raise TypeError(f"{name} must be a tuple {described} of integers, got {shape!r}")
    shape = tuple(shape)
    if len(shape) not in ndims:
        raise ValueError(f"{name} must be {described}, got {shape!r}")
    return tuple(check_int(s, name, minimum=1) for s in shape)


def check_sparse(dots: np.ndarray, name: str) -> None:
    """Refuse a dot image in which dots are not the minority (see MAX_DOT_FRACTION)."""
    fraction = float(np.count_nonzero(dots)) / dots.size
    if fraction > MAX_DOT_FRACTION:
        raise ValueError(
            f"{name} is {fraction:.0%} dots: rings can only be seen in sparse dots "
            f"(at most {MAX_DOT_FRACTION:.0%}; the paper uses 5% per image). Make the "
            "dot images at a lower density, or invert an image of dark dots on white (~image)"
        )


def check_work_size(shape, what: str, advice: str) -> None:
    """Refuse parameters that would make a working array of `shape` exceed MAX_WORK_CELLS."""
    cells = int(np.prod([int(n) for n in shape], dtype=object))
    if cells > MAX_WORK_CELLS:
        size = " x ".join(f"{int(n):.3g}" if n > 10**6 else str(int(n)) for n in shape)
        gib = Decimal(cells) * 8 / 2**30  # Decimal: parameters like 1e200 overflow floats
        raise ValueError(f"{what} would be {size} cells ({gib:.3g} GiB); {advice}")


def check_options(options: dict, allowed, what: str) -> None:
    """Refuse keyword options not in `allowed` (a misspelt option must not pass silently)."""
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise TypeError(
            f"unknown option{'s' if len(unknown) > 1 else ''} {', '.join(unknown)} for {what}; "
            f"the options are {', '.join(allowed)}"
        )


def check_positive(value, name: str, allow_zero: bool = False) -> float:
    value = check_real(value, name)
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return value


def check_fraction(value, name: str) -> float:
    value = check_real(value, name)
    if not 0 < value < 1:
        raise ValueError(f"{name} must lie strictly between 0 and 1, got {value}")
    return value


def check_progress(progress):
    """`progress` unchanged if it is None or a callable ``progress(done, total)``."""
    if progress is not None and not callable(progress):
        raise TypeError(f"progress must be a callable progress(done, total), got {progress!r}")
    return progress


def check_angle(value, name: str = "angle") -> float:
    value = check_real(value, name)
    if value == 0 or abs(value) >= 90:
        raise ValueError(
            f"{name} must be a small non-zero rotation in degrees "
            f"(0 < |{name}| < 90; the paper uses 3 to 5), got {value}"
        )
    return value


def check_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        if isinstance(value, numbers.Real) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer, got {value!r}")
    value = int(value)
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value}")
    return value


def as_point(value, name: str) -> np.ndarray:
    """Return a (row, col) pair as a float array of shape (2,)."""
    try:
        point = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be a (row, col) pair of numbers, got {value!r}") from None
    if point.shape != (2,):
        raise ValueError(f"{name} must be a (row, col) pair, got {value!r}")
    if not np.isfinite(point).all():
        raise ValueError(f"{name} must be finite, got {value!r}")
    return point


def as_points(value, name: str) -> np.ndarray:
    """Return ``(row, col)`` points as a finite float array of shape (N, 2) (N may be 0)."""
    if isinstance(value, (str, bytes)):
        raise TypeError(f"{name} must be (N, 2) (row, col) points, got {value!r}")
    try:
        points = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"{name} must be (N, 2) (row, col) points of numbers") from None
    if points.size == 0:
        return np.empty((0, 2))
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"{name} must be (N, 2) (row, col) points, got shape {points.shape}; "
                         "np.argwhere(dots) gives them for a dot image")
    if not np.isfinite(points).all():
        raise ValueError(f"{name} must be finite: drop its NaN or infinite points first")
    return points


def _stack_length(value, name: str, rgb: bool) -> int | None:
    """Slices of `value` if it is a stack of images, None if it is (or may be) one image.

    An image is 2-D, or 3-D with 3 or 4 channels last (RGB/RGBA) when `rgb`; one more
    leading axis makes a stack, if its images are larger than 4 x 4 px (so that a
    (rows, cols, 2) array is not taken for a stack of 2-px-wide images). More leading
    axes are refused.
    """
    try:
        shape = np.shape(value)
    except (TypeError, ValueError):
        return None  # not array-like: the function's own checks say what is wrong
    image_ndim = 3 if rgb and len(shape) >= 3 and shape[-1] in (3, 4) else 2
    if len(shape) <= image_ndim or shape[0] == 0:
        return None
    if len(shape) == image_ndim + 1 and min(shape[1:3]) <= 4:
        return None  # (rows, cols, 2) or a 3-px-wide "stack": not a stack of images
    if len(shape) > image_ndim + 1:
        kind = "RGB images" if image_ndim == 3 else "images"
        raise ValueError(
            f"{name} has shape {shape}: more than one axis of {kind}; pass one image or "
            f"a stack (slices, rows, cols{', channels' if image_ndim == 3 else ''}), "
            "e.g. reshape a (time, z, rows, cols) array with .reshape(-1, rows, cols)"
        )
    return shape[0]


def slice_by_slice(*names: str, combine: str, rgb: bool = False, broadcast: tuple = ()):
    """Decorate a function of 2-D images so that it also takes stacks, slice by slice.

    When the image arguments `names` are stacks (one axis more than an image:
    ``(slices, rows, cols)``, or ``(slices, rows, cols, 3|4)`` when `rgb`), the
    function runs on each slice and the results are combined: ``"stack"`` stacks
    arrays along a new first axis, ``"tuple"`` returns a tuple, one result per
    slice. All stacked arguments need the same number of slices; an argument named
    in `broadcast` (e.g. ``labels``) may instead be one 2-D image used for every
    slice. Slices are taken lazily, so a dask stack is computed one slice at a time.
    """
    if combine not in ("stack", "tuple"):
        raise ValueError(f"combine must be 'stack' or 'tuple', got {combine!r}")

    def decorate(func):
        signature = inspect.signature(func)
        # Where each image argument sits when passed by position (binding the whole call
        # costs more than a small image's work; it is done for stacks only).
        params = list(signature.parameters.values())
        positions = {n: next((i for i, p in enumerate(params) if p.name == n and p.kind in (
            p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)), len(params)) for n in names}

        @functools.wraps(func)
        def wrapper(*args, **kwargs):
            lengths = {n: _stack_length(args[i] if i < len(args) else kwargs.get(n), n, rgb)
                       for n, i in positions.items()}
            stacked = {n: k for n, k in lengths.items() if k is not None}
            if not stacked:
                return func(*args, **kwargs)
            bound = signature.bind(*args, **kwargs)
            if len(stacked) < len(names) or len(set(stacked.values())) > 1:
                described = ", ".join(
                    f"{n} {np.shape(bound.arguments.get(n))}" for n in names
                )
                raise ValueError(
                    f"stacks must go together with the same number of slices, got {described}; "
                    "pass images of the same kind (all single images, or stacks of equal length)"
                )
            count = next(iter(stacked.values()))
            per_slice = dict(stacked)
            for n in broadcast:
                value = bound.arguments.get(n)
                if value is not None and np.ndim(value) == 3:
                    if np.shape(value)[0] != count:
                        raise ValueError(
                            f"{n} has {np.shape(value)[0]} slices but the images have "
                            f"{count}; pass one 2-D {n} for all slices or one per slice"
                        )
                    per_slice[n] = count
            results = []
            for t in range(count):
                arguments = dict(bound.arguments)
                for n in per_slice:
                    arguments[n] = bound.arguments[n][t]
                call = inspect.BoundArguments(signature, arguments)
                results.append(func(*call.args, **call.kwargs))
            return np.stack(results) if combine == "stack" else tuple(results)

        return wrapper

    return decorate
