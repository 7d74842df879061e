"""Batched multi-objective environments with the Gymnasium / MO-Gymnasium vector-env
conventions, stepped in Rust threads with the GIL released.

    env = diffmorl.envs.make("MO-HalfCheetah-v2", num_envs=101)
    obs, info = env.reset(seed=0)                 # copy i is seeded with 0 + i
    obs, vector_reward, terminated, truncated, info = env.step(actions)

The D4MORL tasks keep their own ids (`MO-HalfCheetah-v2`, …, `MO-Hopper-v3`): they are
not MO-Gymnasium's `mo-*-v5`, whose rewards and limits differ. Spaces are
`gymnasium.spaces.Box` where gymnasium is installed, else `diffmorl.envs.Box` with the
same fields.
"""

from __future__ import annotations

import enum as _enum
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, Union

import numpy as _np
from numpy.typing import ArrayLike, NDArray

from . import _args, _core

__all__ = ["AutoresetMode", "Box", "VectorEnv", "ids", "make", "single_rollout"]

if TYPE_CHECKING:
    # The types describe an environment with gymnasium installed (the spaces, the spec and
    # the base class are gymnasium's); without it the same names are diffmorl's stand-ins
    # below, with the same fields.
    from gymnasium.envs.registration import EnvSpec as _GymEnvSpec
    from gymnasium.spaces import Box as _GymBox
    from gymnasium.vector import AutoresetMode
    from gymnasium.vector import VectorEnv as _GymVectorEnv

    # A batch of observations (num_envs, obs_dim): float64, as MuJoCo computes them.
    _Obs = NDArray[_np.float64]
    # What `VectorEnv.reset` takes as `seed`: one whole number, one per copy, or None.
    _Seeds = Union[_args.Whole, Sequence[_args.Whole], NDArray[_np.integer[Any]], None]
    _Base = _GymVectorEnv[_Obs, NDArray[Any], NDArray[Any]]
    _HAVE_GYMNASIUM: bool
else:
    try:
        from gymnasium.envs.registration import EnvSpec as _GymEnvSpec
        from gymnasium.spaces import Box as _GymBox
        from gymnasium.vector import AutoresetMode
        from gymnasium.vector import VectorEnv as _Base

        _HAVE_GYMNASIUM = True
    except ImportError:
        _HAVE_GYMNASIUM = False

        class _Base:
            """What `gymnasium.vector.VectorEnv` declares, for when gymnasium is absent."""

            metadata = {}
            spec = None
            render_mode = None
            closed = False

            @property
            def unwrapped(self):
                return self

        class AutoresetMode(_enum.Enum):
            """`gymnasium.vector.AutoresetMode` (its members and values), for when gymnasium is absent."""

            NEXT_STEP = "NextStep"
            SAME_STEP = "SameStep"
            DISABLED = "Disabled"


def ids() -> list[str]:
    """The registered environment ids (those `diffmorl envs` lists)."""
    return list(_core.env_ids())


class Box:
    """A box space (the fields of `gymnasium.spaces.Box`) for when gymnasium is absent."""

    def __init__(
        self, low: ArrayLike, high: ArrayLike, shape: Sequence[int] | None = None, dtype: Any = _np.float64
    ) -> None:
        self.dtype = _np.dtype(dtype)
        shp = tuple(shape) if shape is not None else _np.shape(low)
        self.low: NDArray[Any] = _np.broadcast_to(_np.asarray(low, dtype=self.dtype), shp).copy()
        self.high: NDArray[Any] = _np.broadcast_to(_np.asarray(high, dtype=self.dtype), shp).copy()
        self.shape: tuple[int, ...] = shp

    def contains(self, x: ArrayLike) -> bool:
        """Whether `x` has the space's shape, a dtype that casts to its dtype safely and
        lies within the bounds (as `gymnasium.spaces.Box.contains`)."""
        try:
            a = x if isinstance(x, _np.ndarray) else _np.asarray(x, dtype=self.dtype)
        except (TypeError, ValueError):
            return False
        return (
            a.shape == self.shape
            and _np.can_cast(a.dtype, self.dtype)
            and bool(_np.all(a >= self.low) and _np.all(a <= self.high))
        )

    def __contains__(self, x: ArrayLike) -> bool:
        return self.contains(x)

    def __repr__(self) -> str:
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


def _box(low: ArrayLike, high: ArrayLike, shape: tuple[int, ...], dtype: Any) -> _GymBox:
    lo = _np.broadcast_to(_np.asarray(low, dtype=dtype), shape)
    hi = _np.broadcast_to(_np.asarray(high, dtype=dtype), shape)
    if _HAVE_GYMNASIUM:
        return _GymBox(low=lo, high=hi, dtype=dtype)
    # diffmorl's stand-in, typed as gymnasium's Box whose fields it has.
    return Box(lo, hi, shape, dtype)  # type: ignore[return-value]


class EnvSpec:
    """What Gymnasium's `EnvSpec` says of a task that diffmorl knows: its `id` and
    `max_episode_steps` (for when gymnasium is absent; with it, `spec` is gymnasium's)."""

    def __init__(self, id: str, max_episode_steps: int) -> None:
        self.id = id
        self.max_episode_steps = max_episode_steps

    def __repr__(self) -> str:
        return f"EnvSpec(id={self.id!r}, max_episode_steps={self.max_episode_steps})"


def _spec(id: str, max_episode_steps: int) -> _GymEnvSpec:
    if _HAVE_GYMNASIUM:
        return _GymEnvSpec(id=id, max_episode_steps=max_episode_steps)
    return EnvSpec(id, max_episode_steps)  # type: ignore[return-value]


# The Rust core's names of the modes it implements.
_MODES = {AutoresetMode.NEXT_STEP: "next_step", AutoresetMode.DISABLED: "disabled"}


def _mode_name(mode: str | AutoresetMode) -> str:
    if isinstance(mode, AutoresetMode):
        # SAME_STEP is not implemented: its value reaches the Rust core, which refuses it.
        return _MODES.get(mode, str(mode.value))
    return mode


class VectorEnv(_Base):
    """`num_envs` copies of one task, a `gymnasium.vector.VectorEnv` where gymnasium is
    installed. See `make`."""

    metadata: dict[str, Any] = {"autoreset_mode": AutoresetMode.NEXT_STEP}
    spec: _GymEnvSpec
    single_observation_space: _GymBox
    single_action_space: _GymBox
    observation_space: _GymBox
    action_space: _GymBox

    def __init__(
        self,
        id: str,
        num_envs: _args.Whole = 1,
        seed: _args.Whole = 0,
        autoreset_mode: str | AutoresetMode = "next_step",
    ) -> None:
        self._env = _core.VectorEnv(
            id, _args.whole(num_envs, "num_envs", 1), _args.seed(seed), _mode_name(autoreset_mode)
        )
        e = self._env
        # The mode the core implements: next-step (a finished copy is reset by the next
        # `step`, which returns its first observation, reward 0 and no flags) or disabled (a
        # finished copy stays as it ended, earning 0, until `reset` with a reset_mask).
        mode = AutoresetMode.NEXT_STEP if e.autoreset else AutoresetMode.DISABLED
        self.metadata = {"autoreset_mode": mode}
        # Gymnasium's `spec` (its EnvSpec where installed): the id and the episode length.
        self.spec = _spec(e.id, e.max_episode_steps)
        self.spec_id = e.id
        self.num_envs = e.num_envs
        self.objective_names = list(e.objective_names)
        self.max_episode_steps = e.max_episode_steps
        self.hv_reference: NDArray[_np.float64] = _np.asarray(e.hv_reference, dtype=_np.float64)
        n, od, ad, no = e.num_envs, e.obs_dim, e.act_dim, e.n_objectives
        low = _np.asarray(e.action_low, dtype=_np.float64)
        high = _np.asarray(e.action_high, dtype=_np.float64)
        # Observations are float64 (MuJoCo's own numbers, which the agents and the command
        # line's evaluation use unrounded; docs/guide/python.md), actions float32 as in
        # Gymnasium's MuJoCo tasks (`step` takes any real dtype and steps in float64).
        self.single_observation_space = _box(-_np.inf, _np.inf, (od,), _np.float64)
        self.single_action_space = _box(low, high, (ad,), _np.float32)
        self.single_reward_space = _box(-_np.inf, _np.inf, (no,), _np.float64)
        self.observation_space = _box(-_np.inf, _np.inf, (n, od), _np.float64)
        self.action_space = _box(_np.tile(low, (n, 1)), _np.tile(high, (n, 1)), (n, ad), _np.float32)
        self.reward_space = _box(-_np.inf, _np.inf, (n, no), _np.float64)

    def reset(
        self, *, seed: _Seeds = None, options: Mapping[str, Any] | None = None
    ) -> tuple[_Obs, dict[str, Any]]:
        """Starts new episodes: returns (observations (num_envs, obs_dim), info).

        `seed` an int s seeds copy i with s + i; a list gives one seed per copy; None
        continues each copy's seed stream. `options={"reset_mask": mask}` resets only the
        copies where `mask` is True (Gymnasium's convention)."""
        mask = None
        if options and "reset_mask" in options:
            mask = [bool(m) for m in _np.asarray(options["reset_mask"]).reshape(-1)]
        seeds: int | list[int] | None
        if isinstance(seed, (list, tuple, _np.ndarray)):
            seeds = [_args.seed(s) for s in seed]
        elif seed is not None:
            seeds = _args.seed(seed)
        else:
            seeds = None
        return self._env.reset(seeds, mask), {}

    def step(
        self, actions: ArrayLike
    ) -> tuple[_Obs, NDArray[_np.float64], NDArray[_np.bool_], NDArray[_np.bool_], dict[str, Any]]:
        """Steps every copy with its row of `actions` (num_envs, act_dim): returns
        (observations, vector rewards (num_envs, n_objectives), terminated, truncated, info).
        In the default next-step autoreset mode a copy that finished is reset by the next
        call (its action ignored, reward 0, flags False), as Gymnasium's vector envs do."""
        a = _args.floats(actions, "actions")
        if a.ndim == 1 and self.num_envs == 1:
            a = a.reshape(1, -1)
        if a.ndim != 2:
            shape = (self.num_envs, self.single_action_space.shape[0])
            raise _core.DiffmorlError(
                f"actions: has shape {a.shape}, expected (num_envs, act_dim) = {shape}"
            )
        obs, rew, term, trunc = self._env.step(a)
        return obs, rew, term, trunc, {}

    @property
    def returns(self) -> NDArray[_np.float64]:
        """(num_envs, n_objectives): each copy's undiscounted return since its last reset."""
        return self._env.returns

    @property
    def episode_seeds(self) -> list[int]:
        """The seed each copy's current episode was reset with."""
        return list(self._env.episode_seeds)

    @property
    def lengths(self) -> NDArray[_np.int64]:
        """(num_envs,): steps since each copy's last reset."""
        return self._env.lengths

    def close(self, **kwargs: Any) -> None:
        """Nothing to release (kept for the Gymnasium interface)."""
        self.closed = True

    def __repr__(self) -> str:
        return repr(self._env)


def make(
    id: str, num_envs: _args.Whole = 1, seed: _args.Whole = 0, autoreset_mode: str | AutoresetMode = "next_step"
) -> VectorEnv:
    """`num_envs` copies of task `id` as one vector environment.

    `autoreset_mode`: "next_step" (Gymnasium's default: a finished copy is reset by the
    next `step`) or "disabled" (a finished copy stays as it ended, is not stepped again
    and earns reward 0 until `reset`: the mode for evaluating one episode per preference),
    or the `AutoresetMode` member of either; `metadata["autoreset_mode"]` is that member.
    `seed` is the base of the copies' seed streams when `reset` is given none.
    """
    return VectorEnv(id, num_envs, seed, autoreset_mode)


def single_rollout(
    id: str, seed: _args.Whole, actions: ArrayLike
) -> tuple[_Obs, NDArray[_np.float64], NDArray[_np.bool_], NDArray[_np.bool_]]:
    """One episode of task `id` reset with `seed` and stepped with the rows of `actions`
    (T, act_dim) through the plain single-environment interface (no batch, no threads),
    stopping where it ends: (observations (T+1, obs_dim), rewards (T, n_objectives),
    terminated (T,), truncated (T,)). The reference `VectorEnv` is tested against."""
    a = _args.floats(actions, "actions")
    if a.ndim != 2:
        raise _core.DiffmorlError(f"actions: has shape {a.shape}, expected (T, act_dim)")
    return _core.single_env_rollout(id, _args.seed(seed), a)
