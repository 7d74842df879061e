"""Checks of the Python arguments before they reach Rust: a count or seed must be a whole
number in range, so that 2.5 is refused instead of truncated to 2, and -1 or 2**70 is a
`DiffmorlError` instead of an `OverflowError`."""

import numbers as _numbers

import numpy as _np

from . import _core

SEED_MAX = 2**64 - 1
COUNT_MAX = 2**63 - 1


def whole(value, name, low=0, high=COUNT_MAX):
    """`value` as an int in [low, high], else a `DiffmorlError` naming `name`."""
    if isinstance(value, bool) or not isinstance(value, _numbers.Integral):
        raise _core.DiffmorlError(f"{name} = {value!r}: expected a whole number")
    v = int(value)
    if not low <= v <= high:
        raise _core.DiffmorlError(f"{name} = {v}: expected a whole number in [{low}, {high}]")
    return v


def seed(value, name="seed"):
    """A seed: a whole number in [0, 2**64 - 1]."""
    return whole(value, name, 0, SEED_MAX)


def floats(x, name):
    """`x` as a C-contiguous float64 array, else a `DiffmorlError` naming `name` (instead of
    numpy's own ValueError or TypeError)."""
    try:
        return _np.ascontiguousarray(x, dtype=_np.float64)
    except (TypeError, ValueError) as e:
        raise _core.DiffmorlError(f"{name}: expected numbers ({e})") from None


def optional(value, name, low=0, high=COUNT_MAX):
    """`whole`, with None passed through."""
    return None if value is None else whole(value, name, low, high)
