"""Argument fuzzing of the Python functions: hostile values (0, negatives, huge numbers,
NaN, ±inf, wrong types, empty and ragged arrays) for every argument of the metrics, grids,
seeds and environments. Each call must return or raise `DiffmorlError`, never another
exception, a crash or memory beyond a limit: the cases run in a child interpreter under a
4 GB address-space limit, so an abort or a runaway allocation fails the test instead of
the test session."""

import subprocess
import sys
import textwrap

CHILD = textwrap.dedent(
    r"""
    import random, resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (4_000_000_000, resource.RLIM_INFINITY))
    import numpy as np
    import diffmorl
    from diffmorl import envs, metrics

    scalars = [0, -1, -1e300, 1e300, 10**18, 2**70, float("nan"), float("inf"), -float("inf"),
               "x", None, True, 2.5, [], [1, 2], 10**12]
    arrays = [[], [[]], [[1.0, float("nan")]], [[1e308, 1e308], [-1e308, -1e308]], "abc",
              [[1, 2], [3]], np.zeros((2, 2, 2)), [[1.0, 2.0], [2.0, 1.0]], None, 5, [[float("inf"), 0]]]
    good = [[1.0, 2.0], [2.0, 1.0]]
    ref = [0.0, 0.0]
    calls = {
        "preference_grid.n_objectives": lambda v: diffmorl.preference_grid(v, 3),
        "preference_grid.count": lambda v: diffmorl.preference_grid(2, v),
        "evaluation_seeds.seed": lambda v: diffmorl.evaluation_seeds(v, 3),
        "evaluation_seeds.n": lambda v: diffmorl.evaluation_seeds(0, v),
        "evaluation_seeds.episode": lambda v: diffmorl.evaluation_seeds(0, 3, v),
        "envs.make.num_envs": lambda v: envs.make("MO-PointMass", num_envs=v),
        "envs.make.seed": lambda v: envs.make("MO-PointMass", seed=v),
        "VectorEnv.reset.seed": lambda v: envs.make("MO-PointMass", num_envs=2).reset(seed=v),
        "VectorEnv.step.actions": lambda v: (lambda e: (e.reset(seed=0), e.step(np.full((2, 2), v, dtype=float) if isinstance(v, float) else v)))(envs.make("MO-PointMass", num_envs=2)),
        "single_rollout.seed": lambda v: envs.single_rollout("MO-PointMass", v, np.zeros((3, 2))),
        "single_rollout.actions": lambda v: envs.single_rollout("MO-PointMass", 0, v),
    }
    array_calls = {
        "hypervolume.points": lambda v: metrics.hypervolume(v, ref),
        "hypervolume.ref": lambda v: metrics.hypervolume(good, v),
        "sparsity.points": lambda v: metrics.sparsity(v),
        "non_dominated.points": lambda v: metrics.non_dominated(v),
        "expected_utility.weights": lambda v: metrics.expected_utility(good, v),
        "igd.reference_front": lambda v: metrics.igd(good, v),
        "cardinality.points": lambda v: metrics.cardinality(v),
        "maximum_utility_loss.reference_set": lambda v: metrics.maximum_utility_loss(good, v),
        "utility.preferences": lambda v: metrics.utility(good, v, good, ref),
        "utility.reference_point": lambda v: metrics.utility(good, [[0.5, 0.5], [1.0, 0.0]], good, v),
    }
    failures = []
    for table, pool in ((calls, scalars), (array_calls, arrays)):
        for name, call in table.items():
            for v in pool:
                try:
                    call(v)
                except diffmorl.DiffmorlError:
                    pass
                except Exception as e:
                    failures.append(f"{name}({v!r}): {type(e).__name__}: {e}")
    print("\n".join(failures))
    sys.exit(1 if failures else 0)
    """
)


def test_every_argument_returns_or_raises_diffmorl_error_within_a_memory_limit():
    r = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, f"exit {r.returncode}:\n{r.stdout}\n{r.stderr[-3000:]}"
