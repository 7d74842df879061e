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


def test_bad_points_are_errors():
    with pytest.raises(diffmorl.DiffmorlError, match="reference"):
        metrics.hypervolume([[1.0, 2.0]], [0.0, 0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError):
        metrics.hypervolume([[1.0, float("nan")]], [0.0, 0.0])
    with pytest.raises(diffmorl.DiffmorlError, match="expected \\(n_points, n_objectives\\)"):
        metrics.hypervolume(np.zeros((2, 2, 2)), [0.0, 0.0])
