"""Array coercion and checks shared by the model classes.

Each helper either returns a C-contiguous array of the documented dtype or raises
:class:`fhm.errors.ValidationError` naming the attribute and the first offending index.
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError

UNIT_TOLERANCE = 1e-3
"""Largest accepted | |v| - 1 | for a direction that must be a unit vector."""


def first_index(mask: np.ndarray) -> tuple[int, ...]:
    """Index (as a tuple) of the first True element of ``mask``."""
    flat = int(np.flatnonzero(mask.ravel())[0])
    return tuple(int(i) for i in np.unravel_index(flat, mask.shape))


def _short(idx: tuple[int, ...]) -> int | tuple[int, ...]:
    return idx[0] if len(idx) == 1 else idx


def as_array(name: str, value, dtype, shape: tuple, *, kind: str = "f") -> np.ndarray:
    """Coerce ``value`` to a C-contiguous array of ``dtype`` with ``shape``.

    ``shape`` entries are ints (exact) or None (any size). ``kind`` is the accepted input
    kind: "f" accepts floats and integers, "i" accepts integers (and floats holding whole
    numbers), "b" accepts booleans and 0/1 integers.
    """
    try:
        arr = np.asarray(value)
    except Exception as exc:  # ragged lists, objects that are not arrays
        raise ValidationError(f"cannot be read as an array: {exc}", attribute=name) from None
    if arr.dtype == object or arr.dtype.kind not in "biuf":
        raise ValidationError(f"must be numeric, got dtype {arr.dtype}", attribute=name)
    if arr.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, arr.shape)):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValidationError(f"must have shape {want}, got {arr.shape}", attribute=name)
    if kind == "i" and arr.dtype.kind == "f":
        bad = ~np.isfinite(arr) | (arr != np.round(arr))
        if bad.any():
            idx = first_index(bad)
            raise ValidationError(f"must hold integers, got {arr[idx]!r}", attribute=name, index=_short(idx))
    if kind == "b" and arr.dtype.kind != "b":
        bad = (arr != 0) & (arr != 1)
        if bad.any():
            idx = first_index(bad)
            raise ValidationError(f"must hold booleans, got {arr[idx]!r}", attribute=name, index=_short(idx))
    if kind == "i" and arr.dtype.kind in "iu" and arr.size:
        info = np.iinfo(dtype)
        if arr.max() > info.max or arr.min() < info.min:
            bad = (arr > info.max) | (arr < info.min)
            idx = first_index(bad)
            raise ValidationError(f"value {arr[idx]} does not fit in {np.dtype(dtype).name}", attribute=name, index=_short(idx))
    with np.errstate(over="ignore", invalid="ignore"):  # overflow to inf is reported by check_finite
        return np.ascontiguousarray(arr, dtype=dtype)


def check_finite(name: str, arr: np.ndarray) -> None:
    """Raise if any element of ``arr`` is NaN or infinite (or overflowed on the cast to float32)."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = first_index(bad)
        raise ValidationError(f"value {arr[idx]} is not finite (NaN or inf)", attribute=name, index=_short(idx))


def check_min(name: str, arr: np.ndarray, minimum, *, strict: bool = False) -> None:
    """Raise if any element is below ``minimum`` (or not above it when ``strict``)."""
    bad = arr <= minimum if strict else arr < minimum
    if bad.any():
        idx = first_index(bad)
        op = ">" if strict else ">="
        raise ValidationError(f"value {arr[idx]} must be {op} {minimum}", attribute=name, index=_short(idx))


def check_unit_rows(name: str, arr: np.ndarray) -> None:
    """Raise if a row of an (N, 3) array is not a unit vector (within UNIT_TOLERANCE)."""
    norm = np.linalg.norm(arr.astype(np.float64), axis=-1)
    bad = np.abs(norm - 1.0) > UNIT_TOLERANCE
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValidationError(
            f"must be a unit vector, got {arr[i].tolist()} (length {norm[i]:.6g})", attribute=name, index=i
        )


def readonly(arr: np.ndarray) -> np.ndarray:
    """Mark ``arr`` read-only so a validated object cannot be invalidated in place."""
    arr.setflags(write=False)
    return arr


def check_int(name: str, value, minimum: int) -> int:
    """``value`` as an int, or ValidationError naming ``name``: not an integer (bools refused), or below ``minimum``."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ValidationError(f"must be an integer, got {value!r}", attribute=name)
    if int(value) < minimum:
        raise ValidationError(f"must be >= {minimum}, got {value}", attribute=name)
    return int(value)
