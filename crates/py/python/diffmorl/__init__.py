"""diffmorl from Python: D4MORL datasets, multi-objective metrics, batched MO
environments and trained diffmorl agents, on diffmorl's Rust core.

>>> import diffmorl
>>> data = diffmorl.load_dataset("MO-HalfCheetah-v2_50000_expert_uniform.pkl")
>>> env = diffmorl.envs.make("MO-HalfCheetah-v2", num_envs=101)
>>> agent = diffmorl.load_agent("runs/my-diffmorl")        # needs the diffmorl-agent wheel
>>> diffmorl.metrics.hypervolume(returns, ref=[0.0, 0.0])

Everything except `load_agent` works without libtorch. Errors are `DiffmorlError`
(a `ValueError`) with the command line's one-line messages.
"""

from __future__ import annotations

import json as _json
import os as _os
from collections.abc import Iterable
from typing import TYPE_CHECKING, Any, SupportsFloat, Union

import numpy as _np

from ._core import Dataset, DiffmorlError, __version__
from . import _args, _core, envs, metrics
from ._agent import Agent, load_agent

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

    from ._args import Whole

    # A file path as the API takes it.
    StrPath = Union[str, "_os.PathLike[str]"]

__all__ = [
    "Agent",
    "Dataset",
    "DiffmorlError",
    "dataset_from_trajectories",
    "envs",
    "evaluation_seeds",
    "generate",
    "load_agent",
    "load_dataset",
    "make_incomplete",
    "metrics",
    "preference_grid",
    "save_dataset",
    "stats",
]


def load_dataset(path: StrPath) -> Dataset:
    """Loads a dataset: `.pkl` (a D4MORL pickle, read without running any code) or
    `.safetensors` (diffmorl's native format, memory-mapped).

    The result has a flat struct-of-arrays view (`observations`, `next_observations`,
    `actions` as float32, `raw_rewards` float64, `terminals` bool, `preferences` one row
    per trajectory, `offsets`), read-only and without copies, and `trajectories()`, the
    list of D4MORL dicts `pickle.load` gives for the dataset's D4MORL pickle.
    """
    return _core.load_dataset(_os.fspath(path))


def dataset_from_trajectories(trajectories: Iterable[dict[str, Any]], env_id: str | None = None) -> Dataset:
    """A `Dataset` from a list of D4MORL trajectory dicts (keys `observations`,
    `next_observations`, `actions`, `preference`, `terminals`, `raw_rewards`), checked as a
    D4MORL pickle is; `env_id` labels it with a task (checked against the task's shapes)."""
    return _core.dataset_from_trajectories(list(trajectories), env_id)


def save_dataset(
    dataset: Dataset | Iterable[dict[str, Any]], path: StrPath, overwrite: bool = False, env_id: str | None = None
) -> None:
    """Writes `dataset` (a `Dataset` or a list of D4MORL trajectory dicts) atomically to
    `path`: `.pkl` writes a D4MORL pickle, `.safetensors` the native format (which also
    keeps the task id, objective names and lacking region). Refuses to replace an
    existing file unless `overwrite`."""
    if not isinstance(dataset, Dataset):
        dataset = dataset_from_trajectories(dataset, env_id)
    _core.save_dataset(dataset, _os.fspath(path), bool(overwrite))


def make_incomplete(dataset: Dataset, centres: ArrayLike, radii: ArrayLike) -> Dataset:
    """`dataset` without the trajectories whose preference ω lies in any ball
    ‖ω − centres[i]‖₁ ≤ radii[i] · n_objectives (the paper's lacking regions, §5.1)."""
    balls = [[float(x) for x in c] for c in _np.atleast_2d(_np.asarray(centres, dtype=float))]
    sizes = [float(r) for r in _np.atleast_1d(_np.asarray(radii, dtype=float))]
    return _core.make_incomplete(dataset, balls, sizes)


def generate(
    env_id: str,
    quality: str = "expert",
    preferences: str = "uniform",
    trajectories: Whole = 1000,
    seed: Whole = 0,
    policies: StrPath | None = None,
) -> Dataset:
    """A D4MORL-style dataset of `env_id`, generated with D4MORL's PGMORL behaviour
    policies (`quality` expert or amateur, `preferences` uniform, wide or narrow), as
    `diffmorl dataset generate` does. `policies` is the policy file; by default it is
    looked up under `$DIFFMORL_PGMORL` (D4MORL's `pgmorl` folder)."""
    return _core.generate(
        env_id, quality, preferences, _args.whole(trajectories, "trajectories"), _args.seed(seed),
        None if policies is None else _os.fspath(policies),
    )


def stats(dataset: Dataset | StrPath, reference: Iterable[SupportsFloat] | None = None) -> dict[str, Any]:
    """The summary of `diffmorl dataset stats` as a dict (sizes, R_max, preference range,
    behaviour HV against `reference` — default the task's reference point — SP, front size).
    `dataset` is a `Dataset` or a path."""
    if not isinstance(dataset, Dataset):
        dataset = load_dataset(dataset)
    ref = None if reference is None else [float(x) for x in reference]
    out: dict[str, Any] = _json.loads(_core.stats_json(dataset, ref))
    return out


def preference_grid(n_objectives: Whole, count: Whole | None = None) -> NDArray[_np.float64]:
    """The evaluation's preference grid: `count` evenly spaced points of the simplex
    (default 501 for two objectives, 325 for three, as `diffmorl eval`)."""
    return _core.preference_grid(_args.whole(n_objectives, "n_objectives"), _args.optional(count, "count"))


def evaluation_seeds(seed: Whole, n: Whole, episode: Whole = 0) -> tuple[list[int], int]:
    """(environment seeds, agent seed) that `diffmorl eval --seed seed` uses for `n`
    preferences in episode `episode`: reset a `VectorEnv` with the first and the agent
    with the second to reproduce the command line's evaluation."""
    return _core.evaluation_seeds(_args.seed(seed), _args.whole(n, "n"), _args.whole(episode, "episode"))
