"""Multi-objective metrics (maximisation; one row per point), computed in Rust.

Definitions follow PEDA/PGMORL for HV and SP and morl-baselines
(`common/performance_indicators.py`) for EUM, IGD, cardinality and MUL. The hypervolume's
reference point is always an explicit argument. `utility` is the per-preference utility
of `diffmorl eval` (`returns.csv`'s `utility` column):
U(ω) = ω·(G(ω) − z) / max_{p ∈ front} ω·(p − z).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, TypedDict, cast

import numpy as _np

from . import _args, _core

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = [
    "hypervolume",
    "sparsity",
    "non_dominated",
    "pareto_front",
    "return_mismatch",
    "expected_utility",
    "igd",
    "cardinality",
    "maximum_utility_loss",
    "utility",
    "utility_summary",
]


class UtilitySummary(TypedDict):
    """What `utility_summary` returns."""

    mean: float
    p10: float
    min: float
    share_below_0_9: float
    share_below_0_5: float
    defined: int
    undefined: int


def _points(x: ArrayLike, name: str = "points") -> NDArray[_np.float64]:
    a = _args.floats(x, name)
    if a.ndim == 1:
        a = a.reshape(1, -1) if a.size else a.reshape(0, 1)
    if a.ndim != 2:
        raise _core.DiffmorlError(f"{name}: has shape {a.shape}, expected (n_points, n_objectives)")
    return a


def _vector(x: ArrayLike, name: str) -> NDArray[_np.float64]:
    a = _args.floats(x, name)
    if a.ndim != 1:
        raise _core.DiffmorlError(f"{name}: has shape {a.shape}, expected (n_objectives,)")
    return a


def hypervolume(points: ArrayLike, ref: ArrayLike) -> float:
    """Exact hypervolume dominated by `points` (n, d) above the reference point `ref` (d,)."""
    return _core.hypervolume(_points(points), _vector(ref, "ref"))


def sparsity(points: ArrayLike, ref: ArrayLike | None = None) -> float:
    """PGMORL/PEDA sparsity of the non-dominated points (those not above `ref` dropped
    first, where it is given)."""
    return _core.sparsity(_points(points), None if ref is None else _vector(ref, "ref"))


def non_dominated(points: ArrayLike) -> NDArray[_np.int64]:
    """Indices (ascending) of the strictly non-dominated rows (of equal rows, the first)."""
    return _core.non_dominated(_points(points))


def pareto_front(points: ArrayLike) -> NDArray[_np.float64]:
    """The strictly non-dominated rows of `points`."""
    p = _points(points)
    return p[non_dominated(p)]


def return_mismatch(
    preferences: ArrayLike, returns: ArrayLike, reference_preferences: ArrayLike, reference_returns: ArrayLike
) -> NDArray[_np.float64]:
    """Return Mismatch per evaluated preference (the paper's §5.1): the L1 distance from
    each return to the return of the reference trajectory whose preference is L1-nearest
    (ties to the larger ωᵀR). Its mean is the RM of the tables."""
    return _core.return_mismatch(
        _points(preferences, "preferences"),
        _points(returns, "returns"),
        _points(reference_preferences, "reference_preferences"),
        _points(reference_returns, "reference_returns"),
    )


def expected_utility(points: ArrayLike, weights: ArrayLike | None = None) -> float:
    """Expected utility (EUM): the mean over the weights w of max_p w · p, as
    morl-baselines' `expected_utility` (utility = np.dot). `weights` (m, d) default to the
    evaluation's preference grid (`diffmorl.preference_grid(d)`: 501 points for two
    objectives, 325 for three), the weights `diffmorl eval` reports EUM over. morl-baselines
    passes the non-dominated points (use `pareto_front`); dominated ones change nothing."""
    p = _points(points)
    w = _core.preference_grid(p.shape[1], None) if weights is None else _points(weights, "weights")
    return _core.expected_utility(p, w)


def igd(points: ArrayLike, reference_front: ArrayLike) -> float:
    """Inverted generational distance of `points` against `reference_front`: the mean over
    the reference points of the Euclidean distance to the nearest of `points` (pymoo's IGD,
    morl-baselines' `igd(known_front, current_estimate)`; note the argument order here)."""
    return _core.igd(_points(points), _points(reference_front, "reference_front"))


def cardinality(points: ArrayLike) -> int:
    """The number of distinct strictly non-dominated points (morl-baselines' `cardinality`
    of the filtered front)."""
    return _core.cardinality(_points(points))


def maximum_utility_loss(
    front: ArrayLike, reference_set: ArrayLike, weights: ArrayLike | None = None
) -> float:
    """Maximum utility loss (MUL): the largest, over the weights w, of
    max_{r in reference_set} w · r − max_{p in front} w · p, as morl-baselines'
    `maximum_utility_loss(front, reference_set, weights_set)` (utility = np.dot). `weights`
    (m, d) default to the evaluation's preference grid, as for `expected_utility`.
    Dominated points in either set change nothing (weights are non-negative); negative
    where `front` beats `reference_set` for every weight."""
    f = _points(front, "front")
    w = _core.preference_grid(f.shape[1], None) if weights is None else _points(weights, "weights")
    return _core.maximum_utility_loss(f, _points(reference_set, "reference_set"), w)


def _utility_args(
    points: ArrayLike, preferences: ArrayLike, front: ArrayLike, reference_point: ArrayLike
) -> tuple[NDArray[_np.float64], NDArray[_np.float64], NDArray[_np.float64], NDArray[_np.float64]]:
    return (
        _points(points),
        _points(preferences, "preferences"),
        _points(front, "front"),
        _vector(reference_point, "reference_point"),
    )


def utility(
    points: ArrayLike, preferences: ArrayLike, front: ArrayLike, reference_point: ArrayLike
) -> NDArray[_np.float64]:
    """Utility of each preference: U(ω) = ω·(G(ω) − z) / max_{p in front} ω·(p − z) for
    the rows G of `points` (n, d) achieved at the rows ω of `preferences` (n, d), with
    z = `reference_point` (d,), the task's HV reference (the origin for the D4MORL tasks).
    1: as good for ω as the best point of `front`. NaN where undefined: the denominator is
    <= 0 (no point of `front` above z in the direction ω)."""
    return _core.utility(*_utility_args(points, preferences, front, reference_point))


def utility_summary(
    points: ArrayLike, preferences: ArrayLike, front: ArrayLike, reference_point: ArrayLike
) -> UtilitySummary:
    """The summary `diffmorl eval` writes per seed of `utility(...)`: a dict with `mean`,
    `p10` (`np.percentile(U, 10)`), `min`, `share_below_0_9`, `share_below_0_5` over the
    preferences where U is defined (NaN if it is nowhere), and the counts `defined` and
    `undefined`."""
    summary = _core.utility_summary(*_utility_args(points, preferences, front, reference_point))
    return cast(UtilitySummary, summary)
