"""Our HV, IGD, EUM, cardinality, sparsity and MUL against morl-baselines' own functions.

`morl_baselines.common.performance_indicators` (the PyPI package `morl-baselines`,
version 1.3.0, installed by scripts/python-test.sh with `--no-deps`) imports only numpy
and pymoo, and `morl_baselines.common.pareto` / `.weights` only numpy, scipy and pymoo,
so no torch is needed to run morl-baselines' real code. We call it as its
`log_all_multi_policy_metrics` does: on `filter_pareto_dominated(current_front)`, with
weights from its `equally_spaced_weights` (EUM) and pymoo's Riesz-energy directions cast
to float32 (MUL).
"""

import numpy as np
import pytest

from diffmorl import metrics

pi = pytest.importorskip("morl_baselines.common.performance_indicators")
pareto = pytest.importorskip("morl_baselines.common.pareto")
mb_weights = pytest.importorskip("morl_baselines.common.weights")
from pymoo.util.ref_dirs import get_reference_directions  # noqa: E402  (after the skips)


def random_front(rng, n, d):
    """Integer-valued points (ties), half of them then repeated (duplicates), some below 0
    and many dominated."""
    pts = rng.integers(-2, 9, size=(n, d)).astype(float)
    return np.vstack([pts, pts[: n // 2]])


CASES = [(d, seed) for d in (2, 3) for seed in range(6)]


@pytest.mark.parametrize("d,seed", CASES)
def test_indicators_equal_morl_baselines(d, seed):
    import morl_baselines

    assert morl_baselines.__version__ == "1.3.0"
    rng = np.random.default_rng(100 * d + seed)
    points = random_front(rng, 40, d)
    filtered = pareto.filter_pareto_dominated(points)
    # The test data must hold what the filter removes, or it would test nothing.
    assert len(filtered) < len(np.unique(points, axis=0)) < len(points)
    ours_front = metrics.pareto_front(points)
    assert {tuple(p) for p in ours_front} == {tuple(p) for p in filtered}

    ref_point = np.full(d, -1.0)
    assert metrics.hypervolume(points, ref_point) == pytest.approx(
        pi.hypervolume(ref_point, list(filtered)), rel=1e-12
    )
    assert metrics.hypervolume(points, ref_point) == pytest.approx(
        pi.hypervolume(ref_point, list(points)), rel=1e-12
    )

    known = rng.uniform(-1, 9, size=(25, d))
    assert metrics.igd(ours_front, known) == pytest.approx(
        pi.igd(known_front=list(known), current_estimate=list(filtered)), rel=1e-12
    )

    w = np.array(mb_weights.equally_spaced_weights(d, 30))
    assert metrics.expected_utility(points, w) == pytest.approx(pi.expected_utility(list(filtered), w), rel=1e-12)

    assert metrics.cardinality(points) == pi.cardinality(list(filtered))

    # morl-baselines' sparsity is the bare formula on the front it is given. Ours is PEDA's
    # rule (points below the reference, default 0, dropped; duplicates on the front kept),
    # so on the filtered front with a reference below every point the two agree ...
    assert metrics.sparsity(ours_front, ours_front.min(axis=0)) == pytest.approx(
        pi.sparsity(list(filtered)), rel=1e-12
    )

    # MUL as log_all_multi_policy_metrics computes it, against a reference set with
    # dominated points of its own.
    reference_set = np.vstack([ours_front + rng.integers(0, 3, size=ours_front.shape), known])
    energy = get_reference_directions("energy", d, 20, seed=seed).astype(np.float32)
    expected = pi.maximum_utility_loss(list(filtered), list(reference_set), energy)
    assert metrics.maximum_utility_loss(points, reference_set, energy) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    assert metrics.maximum_utility_loss(filtered, reference_set, energy) == pytest.approx(expected, rel=1e-12, abs=1e-12)
    # Against itself nothing is lost; a reference set it beats gives a negative loss.
    assert metrics.maximum_utility_loss(points, filtered, energy) == 0.0
    below = filtered - 1.0
    assert metrics.maximum_utility_loss(points, below, energy) == pytest.approx(
        pi.maximum_utility_loss(list(filtered), list(below), energy), rel=1e-12
    )
    assert metrics.maximum_utility_loss(points, below, energy) < 0


def test_sparsity_differs_from_morl_baselines_where_peda_does():
    """... but not on what PEDA does differently: duplicates on the front count (and lower
    SP), points below 0 are dropped. morl-baselines' value here is its formula on the
    filtered front."""
    points = np.array([[0.0, 4.0], [2.0, 2.0], [2.0, 2.0], [4.0, 0.0]])
    filtered = pareto.filter_pareto_dominated(points)
    # Gaps 2, 2 per objective: (4 + 4) · 2 / (N − 1), N = 3 for morl-baselines, 4 for PEDA.
    assert pi.sparsity(list(filtered)) == pytest.approx(16 / 2)
    assert metrics.sparsity(points) == pytest.approx(16 / 3)
    with_negative = np.array([[-1.0, 5.0], [0.0, 4.0], [4.0, 0.0]])
    assert pi.sparsity(list(pareto.filter_pareto_dominated(with_negative))) == pytest.approx((1 + 16 + 1 + 16) / 2)
    assert metrics.sparsity(with_negative) == pytest.approx(32 / 1)
