"""Input checks shared by every public function.

Each check raises ``TypeError`` for the wrong kind of input and ``ValueError``
for the right kind with impossible values, with a message that says what to do.
"""

from __future__ import annotations

import numbers

import numpy as np

__all__ = [
    "as_gray_image",
    "as_dot_image",
    "as_image_stack_or_image",
    "check_same_shape",
    "check_positive",
    "check_fraction",
    "check_angle",
    "check_int",
    "as_point",
]


def _as_real_array(image, name: str) -> np.ndarray:
    if isinstance(image, (str, bytes)) or image is None:
        raise TypeError(f"{name} must be an image array, got {type(image).__name__}")
    arr = np.asarray(image)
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


def as_gray_image(image, name: str = "image", min_size: int = 1) -> np.ndarray:
    """Return a 2-D float64 copy of `image`; RGB(A) (last axis 3 or 4) goes to gray."""
    arr = _as_real_array(image, name)
    if arr.ndim == 3 and arr.shape[-1] in (3, 4):
        rgb = arr[..., :3].astype(np.float64)
        arr = rgb @ np.array([0.2125, 0.7154, 0.0721])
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
    return np.array(arr, dtype=np.float64)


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
                f"{name} is not a dot image (it holds values other than 0 and 1); "
                "convert gray images with napari_moire.to_dots first"
            )
    return np.array(arr != 0)


def as_image_stack_or_image(image, name: str = "image") -> np.ndarray:
    """Return `image` as an array, checked for dtype, emptiness and finiteness only."""
    return _as_real_array(image, name)


def check_same_shape(a: np.ndarray, b: np.ndarray, names=("a", "b")) -> None:
    if a.shape != b.shape:
        raise ValueError(
            f"{names[0]} {a.shape} and {names[1]} {b.shape} must have the same shape; "
            "crop or resize one of them"
        )


def _check_real_scalar(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}")
    return value


def check_positive(value, name: str, allow_zero: bool = False) -> float:
    value = _check_real_scalar(value, name)
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be {bound}, got {value}")
    return value


def check_fraction(value, name: str) -> float:
    value = _check_real_scalar(value, name)
    if not 0 < value < 1:
        raise ValueError(f"{name} must lie strictly between 0 and 1, got {value}")
    return value


def check_angle(value, name: str = "angle") -> float:
    value = _check_real_scalar(value, name)
    if value == 0 or abs(value) >= 90:
        raise ValueError(
            f"{name} must be a small non-zero rotation in degrees "
            f"(0 < |{name}| < 90; the paper uses 3 to 5), got {value}"
        )
    return value


def check_int(value, name: str, minimum: int = 1) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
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
