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

import numpy as _np

from . import _args, _core

__all__ = ["Box", "VectorEnv", "ids", "make", "single_rollout"]


def ids():
    """The registered environment ids (those `diffmorl envs` lists)."""
    return list(_core.env_ids())


class Box:
    """A box space (the fields of `gymnasium.spaces.Box`) for when gymnasium is absent."""

    def __init__(self, low, high, shape=None, dtype=_np.float64):
        self.dtype = _np.dtype(dtype)
        shape = tuple(shape) if shape is not None else _np.shape(low)
        self.low = _np.broadcast_to(_np.asarray(low, dtype=self.dtype), shape).copy()
        self.high = _np.broadcast_to(_np.asarray(high, dtype=self.dtype), shape).copy()
        self.shape = shape

    def contains(self, x):
        x = _np.asarray(x)
        return x.shape == self.shape and bool(_np.all(x >= self.low) and _np.all(x <= self.high))

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"


def _box(low, high, shape, dtype):
    try:
        from gymnasium.spaces import Box as GymBox
    except ImportError:
        return Box(low, high, shape, dtype)
    return GymBox(low=_np.broadcast_to(low, shape).astype(dtype), high=_np.broadcast_to(high, shape).astype(dtype), dtype=dtype)


class EnvSpec:
    """What Gymnasium's `EnvSpec` says of a task that diffmorl knows: its `id` and
    `max_episode_steps`."""

    def __init__(self, id, max_episode_steps):
        self.id = id
        self.max_episode_steps = max_episode_steps

    def __repr__(self):
        return f"EnvSpec(id={self.id!r}, max_episode_steps={self.max_episode_steps})"


class VectorEnv:
    """`num_envs` copies of one task. See `make`."""

    metadata = {"autoreset_mode": "next_step"}

    def __init__(self, id, num_envs=1, seed=0, autoreset_mode="next_step"):
        self._env = _core.VectorEnv(id, _args.whole(num_envs, "num_envs", 1), _args.seed(seed), autoreset_mode)
        e = self._env
        self.metadata = {"autoreset_mode": autoreset_mode}
        # Gymnasium's `spec` (an EnvSpec there): the id and the episode length.
        self.spec = EnvSpec(e.id, e.max_episode_steps)
        self.spec_id = e.id
        self.num_envs = e.num_envs
        self.objective_names = list(e.objective_names)
        self.max_episode_steps = e.max_episode_steps
        self.hv_reference = _np.asarray(e.hv_reference)
        n, od, ad, no = e.num_envs, e.obs_dim, e.act_dim, e.n_objectives
        low, high = _np.asarray(e.action_low), _np.asarray(e.action_high)
        self.single_observation_space = _box(-_np.inf, _np.inf, (od,), _np.float64)
        self.single_action_space = _box(low, high, (ad,), _np.float32)
        self.single_reward_space = _box(-_np.inf, _np.inf, (no,), _np.float64)
        self.observation_space = _box(-_np.inf, _np.inf, (n, od), _np.float64)
        self.action_space = _box(_np.tile(low, (n, 1)), _np.tile(high, (n, 1)), (n, ad), _np.float32)
        self.reward_space = _box(-_np.inf, _np.inf, (n, no), _np.float64)

    def reset(self, *, seed=None, options=None):
        """Starts new episodes: returns (observations (num_envs, obs_dim), info).

        `seed` an int s seeds copy i with s + i; a list gives one seed per copy; None
        continues each copy's seed stream. `options={"reset_mask": mask}` resets only the
        copies where `mask` is True (Gymnasium's convention)."""
        mask = None
        if options and "reset_mask" in options:
            mask = [bool(m) for m in _np.asarray(options["reset_mask"]).reshape(-1)]
        if isinstance(seed, (list, tuple, _np.ndarray)):
            seed = [_args.seed(s) for s in seed]
        elif seed is not None:
            seed = _args.seed(seed)
        return self._env.reset(seed, mask), {}

    def step(self, actions):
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
    def returns(self):
        """(num_envs, n_objectives): each copy's undiscounted return since its last reset."""
        return self._env.returns

    @property
    def episode_seeds(self):
        """The seed each copy's current episode was reset with."""
        return list(self._env.episode_seeds)

    @property
    def lengths(self):
        """(num_envs,): steps since each copy's last reset."""
        return self._env.lengths

    def close(self):
        """Nothing to release (kept for the Gymnasium interface)."""

    def __repr__(self):
        return repr(self._env)


def make(id, num_envs=1, seed=0, autoreset_mode="next_step"):
    """`num_envs` copies of task `id` as one vector environment.

    `autoreset_mode`: "next_step" (Gymnasium's default: a finished copy is reset by the
    next `step`) or "disabled" (a finished copy stays as it ended, is not stepped again
    and earns reward 0 until `reset`: the mode for evaluating one episode per preference).
    `seed` is the base of the copies' seed streams when `reset` is given none.
    """
    return VectorEnv(id, num_envs, seed, autoreset_mode)


def single_rollout(id, seed, actions):
    """One episode of task `id` reset with `seed` and stepped with the rows of `actions`
    (T, act_dim) through the plain single-environment interface (no batch, no threads),
    stopping where it ends: (observations (T+1, obs_dim), rewards (T, n_objectives),
    terminated (T,), truncated (T,)). The reference `VectorEnv` is tested against."""
    a = _args.floats(actions, "actions")
    if a.ndim != 2:
        raise _core.DiffmorlError(f"actions: has shape {a.shape}, expected (T, act_dim)")
    return _core.single_env_rollout(id, _args.seed(seed), a)
