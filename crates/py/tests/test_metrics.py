"""Metrics against pymoo and brute force on the same points."""

import itertools

import numpy as np
import pytest

import diffmorl
from diffmorl import metrics

pymoo_hv = pytest.importorskip("pymoo.indicators.hv")


def brute_non_dominated(p):
    keep = []
    for i, a in enumerate(p):
        dominated = any(np.all(b >= a) and np.any(b > a) for b in p)
        duplicate = any(np.array_equal(p[j], a) for j in range(i))
        if not dominated and not duplicate:
            keep.append(i)
    return keep


@pytest.mark.parametrize("d,n", [(2, 501), (3, 200), (4, 60)])
def test_hypervolume_equals_pymoo(d, n):
    rng = np.random.default_rng(d)
    points = rng.uniform(0, 10, size=(n, d))
    ref = np.full(d, 1.0)
    # pymoo minimises: negate points and reference (as morl-baselines does).
    expected = pymoo_hv.HV(ref_point=-ref)(-points)
    assert metrics.hypervolume(points, ref) == pytest.approx(expected, rel=1e-12)


def test_non_dominated_and_sparsity_by_brute_force():
    rng = np.random.default_rng(9)
    pts = np.round(rng.uniform(0, 5, size=(80, 2)), 1)
    nd = metrics.non_dominated(pts)
    assert list(nd) == brute_non_dominated(pts)
    front = pts[nd]
    # PGMORL sparsity: per objective, squared gaps of the sorted front, over (n - 1).
    expected = sum(np.sum(np.diff(np.sort(front[:, j])) ** 2) for j in range(2)) / (len(front) - 1)
    assert metrics.sparsity(pts) == pytest.approx(expected, rel=1e-12)


def test_eum_igd_cardinality_equal_pymoo_and_morl_baselines():
    from pymoo.indicators.igd import IGD

    rng = np.random.default_rng(4)
    points = rng.uniform(0, 10, size=(300, 2))
    front = metrics.pareto_front(points)
    weights = diffmorl.preference_grid(2, 101)
    # morl-baselines: expected_utility(front, weights_set) = mean_w max_p np.dot(w, p).
    expected = np.mean([np.max(front @ w) for w in weights])
    assert metrics.expected_utility(front, weights) == pytest.approx(expected, rel=1e-12)
    assert metrics.expected_utility(points, weights) == pytest.approx(expected, rel=1e-12)
    default = np.mean([np.max(front @ w) for w in diffmorl.preference_grid(2)])
    assert metrics.expected_utility(front) == pytest.approx(default, rel=1e-12)
    known = rng.uniform(0, 10, size=(50, 2))
    assert metrics.igd(front, known) == pytest.approx(IGD(known)(front), rel=1e-12)
    assert metrics.cardinality(points) == len(front) == len(brute_non_dominated(points))
    assert metrics.cardinality(np.vstack([front, front])) == len(front)


def test_return_mismatch_by_hand():
    prefs = np.array([[0.0, 1.0], [0.5, 0.5]])
    returns = np.array([[1.0, 9.0], [5.0, 5.0]])
    ref_prefs = np.array([[0.1, 0.9], [0.6, 0.4]])
    ref_returns = np.array([[2.0, 10.0], [6.0, 3.0]])
    np.testing.assert_allclose(metrics.return_mismatch(prefs, returns, ref_prefs, ref_returns), [2.0, 3.0])


def test_utility_by_hand_and_against_numpy():
    front = np.array([[4.0, 0.0], [3.0, 3.0], [0.0, 4.0], [1.0, 1.0]])
    prefs = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    returns = np.array([[2.0, 0.0], [3.0, 3.0], [1.0, 5.0]])
    np.testing.assert_array_equal(metrics.utility(returns, prefs, front, [0.0, 0.0]), [0.5, 1.0, 1.25])
    # z shifts both: (2 − 1) / (4 − 1) at ω = (1, 0); undefined (NaN) where no front point
    # lies above z in the direction ω.
    u = metrics.utility(returns, prefs, front, [1.0, 5.0])
    assert u[0] == pytest.approx(1 / 3) and np.isnan(u[1]) and np.isnan(u[2])
    s = metrics.utility_summary(returns, prefs, front, [1.0, 5.0])
    assert (s["defined"], s["undefined"]) == (1, 2) and s["mean"] == pytest.approx(1 / 3)
    none = metrics.utility_summary(returns, prefs, front, [9.0, 9.0])
    assert none["defined"] == 0 and np.isnan(none["p10"])
    # Random MO-LQR-like returns (negative, reference point below them), against numpy.
    rng = np.random.default_rng(5)
    prefs = diffmorl.preference_grid(2, 51)
    front = rng.uniform(-300, -50, size=(40, 2))
    returns = rng.uniform(-340, -20, size=(51, 2))
    z = np.array([-350.0, -400.0])
    expected = np.sum(prefs * (returns - z), axis=1) / np.max((front - z) @ prefs.T, axis=0)
    u = metrics.utility(returns, prefs, front, z)
    np.testing.assert_allclose(u, expected, rtol=1e-12)
    s = metrics.utility_summary(returns, prefs, front, z)
    assert s["mean"] == pytest.approx(np.mean(u), rel=1e-12)
    # Bit for bit numpy's default (linear) percentile of the same values.
    assert s["p10"] == np.percentile(u, 10)
    assert s["min"] == np.min(u)
    assert s["share_below_0_9"] == np.mean(u < 0.9) and s["share_below_0_5"] == np.mean(u < 0.5)
    assert 0 < s["share_below_0_5"] < s["share_below_0_9"] < 1
    assert (s["defined"], s["undefined"]) == (51, 0)


def test_maximum_utility_loss_by_hand():
    reference = np.array([[4.0, 0.0], [3.0, 3.0], [0.0, 4.0]])
    w = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0]])
    # The reference's best: 4, 3, 4; (2, 2) reaches 2 everywhere.
    assert metrics.maximum_utility_loss([[2.0, 2.0]], reference, w) == 2.0
    assert metrics.maximum_utility_loss(reference, reference) == 0.0
    # Default weights: the 501-point grid, whose worst weight for (2, 2) is an end.
    assert metrics.maximum_utility_loss([[2.0, 2.0]], reference) == pytest.approx(2.0)


def test_bad_points_are_errors():
    with pytest.raises(diffmorl.DiffmorlError, match="reference"):
        metrics.hypervolume([[1.0, 2.0]], [0.0, 0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError):
        metrics.hypervolume([[1.0, float("nan")]], [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="expected \\(n_points, n_objectives\\)"):
        metrics.hypervolume(np.zeros((2, 2, 2)), [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="preferences vs returns: lengths differ"):
        metrics.utility([[1.0, 2.0]], [[0.5, 0.5], [1.0, 0.0]], [[1.0, 1.0]], [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="preferences\\[0\\]\\[1\\] is negative"):
        metrics.utility([[1.0, 2.0]], [[1.5, -0.5]], [[1.0, 1.0]], [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="front is empty"):
        metrics.utility_summary([[1.0, 2.0]], [[0.5, 0.5]], np.zeros((0, 2)), [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="reference point has 3 coordinates"):
        metrics.utility([[1.0, 2.0]], [[0.5, 0.5]], [[1.0, 1.0]], [0.0, 0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="reference_set\\[0\\] has 3 coordinates"):
        metrics.maximum_utility_loss([[1.0, 2.0]], [[1.0, 2.0, 3.0]], [[1.0, 0.0]])
    with pytest.raises(diffmorl.DiffmorlError, match="weights is empty"):
        metrics.maximum_utility_loss([[1.0, 2.0]], [[1.0, 2.0]], np.zeros((0, 2)))
    # Not numbers at all: once numpy's own ValueError.
    with pytest.raises(diffmorl.DiffmorlError, match="points: expected numbers"):
        metrics.hypervolume("abc", [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="ref: expected numbers"):
        metrics.hypervolume([[1.0, 2.0]], ["x", 0.0])
