"""Checks of the Python arguments before they reach Rust: a count or seed must be a whole
number in range, so that 2.5 is refused instead of truncated to 2, and -1 or 2**70 is a
`DiffmorlError` instead of an `OverflowError`."""

from __future__ import annotations

import numbers as _numbers
from typing import TYPE_CHECKING, Any, Union

import numpy as _np

from . import _core

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    # A whole number as the API takes it: a Python int or a numpy integer.
    Whole = Union[int, _np.integer[Any]]

SEED_MAX = 2**64 - 1
COUNT_MAX = 2**63 - 1


def whole(value: object, name: str, low: int = 0, high: int = COUNT_MAX) -> int:
    """`value` as an int in [low, high], else a `DiffmorlError` naming `name`."""
    if isinstance(value, bool) or not isinstance(value, _numbers.Integral):
        raise _core.DiffmorlError(f"{name} = {value!r}: expected a whole number")
    v = int(value)
    if not low <= v <= high:
        raise _core.DiffmorlError(f"{name} = {v}: expected a whole number in [{low}, {high}]")
    return v


def seed(value: object, name: str = "seed") -> int:
    """A seed: a whole number in [0, 2**64 - 1]."""
    return whole(value, name, 0, SEED_MAX)


def floats(x: ArrayLike, name: str) -> NDArray[_np.float64]:
    """`x` as a C-contiguous float64 array, else a `DiffmorlError` naming `name` (instead of
    numpy's own ValueError or TypeError)."""
    try:
        return _np.ascontiguousarray(x, dtype=_np.float64)
    except (TypeError, ValueError) as e:
        raise _core.DiffmorlError(f"{name}: expected numbers ({e})") from None


def optional(value: object, name: str, low: int = 0, high: int = COUNT_MAX) -> int | None:
    """`whole`, with None passed through."""
    return None if value is None else whole(value, name, low, high)
