"""`diffmorl.envs.VectorEnv` as a `gymnasium.vector.VectorEnv`.

Gymnasium's `check_env` takes single environments only (it refuses anything that is not a
`gymnasium.Env`), so this applies the parts of it that fit a vector environment (the
passive checkers of spaces and observations, reset and step determinism, no reused
buffers) and checks the rest of the vector-env contract itself: batched spaces, shapes and
dtypes of what reset and step return, keyword-only reset, and autoreset as
`metadata["autoreset_mode"]` declares it.
"""

import inspect
import warnings

import numpy as np
import pytest

gym = pytest.importorskip(
    "gymnasium", minversion="1.0", reason="gymnasium is not installed (scripts/python-test.sh installs it)"
)
from gymnasium.utils.env_checker import data_equivalence  # noqa: E402
from gymnasium.utils.passive_env_checker import (  # noqa: E402
    check_action_space,
    check_obs,
    check_observation_space,
    data_shares_objects,
)
from gymnasium.vector import AutoresetMode  # noqa: E402
from gymnasium.vector.utils import batch_space  # noqa: E402

from diffmorl import envs  # noqa: E402

TASKS = ["MO-LQR-2obj", "MO-PointMass", "MO-HalfCheetah-v2", "MO-Hopper-v2"]
N = 3


@pytest.fixture(autouse=True)
def gymnasium_warnings_are_errors():
    # Gymnasium's checkers report through `logger.warn` (warnings.warn): make each an error.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


@pytest.mark.parametrize("mode", ["next_step", "disabled"])
def test_is_a_gymnasium_vector_env(mode):
    env = envs.make("MO-Hopper-v3", num_envs=N, autoreset_mode=mode)
    assert isinstance(env, gym.vector.VectorEnv) and env.unwrapped is env
    assert envs.AutoresetMode is AutoresetMode
    expected = AutoresetMode.NEXT_STEP if mode == "next_step" else AutoresetMode.DISABLED
    assert env.metadata["autoreset_mode"] is expected
    assert isinstance(env.spec, gym.envs.registration.EnvSpec)
    assert env.spec.id == "MO-Hopper-v3" and env.spec.max_episode_steps == env.max_episode_steps
    assert isinstance(env.num_envs, int) and env.num_envs == N and env.render_mode is None
    assert not env.closed
    env.close()
    env.close()  # closing twice is allowed
    assert env.closed


@pytest.mark.parametrize("task", TASKS)
def test_spaces(task):
    env = envs.make(task, num_envs=N)
    for space in [env.single_observation_space, env.single_action_space, env.single_reward_space,
                  env.observation_space, env.action_space, env.reward_space]:
        assert isinstance(space, gym.spaces.Box)
    check_observation_space(env.single_observation_space)
    check_observation_space(env.observation_space)
    check_action_space(env.single_action_space)
    check_action_space(env.action_space)
    # The batched spaces are the single ones batched as gymnasium batches them.
    assert env.observation_space == batch_space(env.single_observation_space, N)
    assert env.action_space == batch_space(env.single_action_space, N)
    assert env.reward_space == batch_space(env.single_reward_space, N)
    # float64 observations (MuJoCo's numbers, unrounded; docs/guide/python.md), float32
    # actions (as in Gymnasium's MuJoCo tasks), float64 vector rewards.
    assert env.single_observation_space.dtype == np.float64
    assert env.single_action_space.dtype == np.float32
    assert env.single_reward_space.dtype == np.float64
    assert env.single_reward_space.shape == (len(env.objective_names),)


def check_batch(env, obs, method):
    """`obs` is a fresh batch in the observation space, each row in the single one."""
    assert isinstance(obs, np.ndarray) and obs.shape == env.observation_space.shape
    assert obs.dtype == env.observation_space.dtype
    check_obs(obs, env.observation_space, method)
    for row in obs:
        check_obs(row, env.single_observation_space, method)


@pytest.mark.parametrize("task", TASKS)
def test_reset_and_step_return_data_in_the_spaces(task):
    env = envs.make(task, num_envs=N)
    result = env.reset(seed=123)
    assert isinstance(result, tuple) and len(result) == 2
    obs, info = result
    check_batch(env, obs, "reset")
    assert isinstance(info, dict)
    env.action_space.seed(0)
    previous = (obs, info)
    for _ in range(25):
        actions = env.action_space.sample()  # float32, as the space says
        assert actions in env.action_space
        result = env.step(actions)
        assert isinstance(result, tuple) and len(result) == 5
        obs, reward, terminated, truncated, info = result
        check_batch(env, obs, "step")
        assert reward.shape == (N, len(env.objective_names)) and reward in env.reward_space
        for flags in (terminated, truncated):
            assert isinstance(flags, np.ndarray) and flags.dtype == np.bool_ and flags.shape == (N,)
        assert isinstance(info, dict)
        # New arrays on every call: users keep what they are given.
        assert not data_shares_objects(previous, (obs, info))
        assert not np.shares_memory(reward, env.step(actions)[1])
        previous = (obs, info)


def test_reset_and_step_are_deterministic():
    a, b = envs.make("MO-HalfCheetah-v2", num_envs=N), envs.make("MO-HalfCheetah-v2", num_envs=N)
    first, _ = a.reset(seed=123)
    again, _ = a.reset(seed=123)
    assert data_equivalence(first, again, exact=True)
    # seed=None continues the seed stream: new episodes, the same in every copy of the env.
    na, _ = a.reset()
    _, _ = b.reset(seed=123)
    nb, _ = b.reset()
    assert data_equivalence(na, nb, exact=True) and not data_equivalence(first, na)
    a.reset(seed=5)
    b.reset(seed=5)
    a.action_space.seed(1)
    for _ in range(10):
        actions = a.action_space.sample()
        assert data_equivalence(a.step(actions), b.step(actions), exact=True)


def test_reset_takes_gymnasiums_keyword_only_arguments():
    env = envs.make("MO-LQR-2obj", num_envs=N)
    params = inspect.signature(env.reset).parameters
    base = inspect.signature(gym.vector.VectorEnv.reset).parameters
    assert list(params) == [p for p in base if p != "self"] == ["seed", "options"]
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY and p.default is None for p in params.values())
    with pytest.raises(TypeError):
        env.reset(0)


def run_until_episodes_end(env, rng, steps=400):
    """Steps `env` (a MO-Hopper, which falls within dozens of steps under large random
    actions) and yields (t, observations, rewards, terminated, truncated, lengths, seeds before)."""
    act_high = env.single_action_space.high
    for t in range(steps):
        seeds = env.episode_seeds
        obs, rew, te, tr, _ = env.step(rng.uniform(-act_high, act_high, size=env.action_space.shape))
        yield t, obs, rew, te, tr, env.lengths.copy(), seeds


def test_autoreset_as_the_metadata_declares_next_step():
    env = envs.make("MO-Hopper-v2", num_envs=4)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    env.reset(seed=11)
    ended, resets = np.zeros(4, dtype=bool), 0
    prev_len = np.zeros(4, dtype=np.int64)
    for t, obs, rew, te, tr, lengths, seeds in run_until_episodes_end(env, np.random.default_rng(3)):
        for i in range(4):
            if ended[i]:
                # Next-step autoreset: this step reset copy i, ignoring its action: the new
                # episode's first observation, reward 0, neither flag.
                assert not te[i] and not tr[i] and np.all(rew[i] == 0) and lengths[i] == 0
                assert env.episode_seeds[i] != seeds[i]
                first, *_ = envs.single_rollout("MO-Hopper-v2", env.episode_seeds[i], np.zeros((0, 3)))
                np.testing.assert_array_equal(obs[i], first[0])
                resets += 1
            else:
                # The others step on: one step longer.
                assert lengths[i] == prev_len[i] + 1
        ended = te | tr
        prev_len = lengths
    assert resets >= 4


def test_autoreset_as_the_metadata_declares_disabled():
    env = envs.make("MO-Hopper-v2", num_envs=4, autoreset_mode="disabled")
    assert env.metadata["autoreset_mode"] is AutoresetMode.DISABLED
    env.reset(seed=11)
    done = np.zeros(4, dtype=bool)
    last_obs = last_len = None
    for t, obs, rew, te, tr, lengths, _ in run_until_episodes_end(env, np.random.default_rng(3)):
        if last_obs is not None:
            # No autoreset: a finished copy stays as it ended, earns 0 and keeps its flags.
            np.testing.assert_array_equal(obs[done], last_obs[done])
            np.testing.assert_array_equal(lengths[done], last_len[done])
            assert np.all(rew[done] == 0) and np.all((te | tr)[done])
        done |= te | tr
        last_obs, last_len = obs, lengths
        if 0 < done.sum() < 4:
            break
    assert 0 < done.sum() < 4
    # The user resets the finished copies with Gymnasium's reset_mask; the others go on.
    running = env.lengths.copy()
    obs, _ = env.reset(options={"reset_mask": done})
    np.testing.assert_array_equal(obs[~done], last_obs[~done])
    assert np.all(env.lengths[done] == 0) and np.all(env.lengths[~done] == running[~done])
    for i in np.flatnonzero(done):
        first, *_ = envs.single_rollout("MO-Hopper-v2", env.episode_seeds[i], np.zeros((0, 3)))
        np.testing.assert_array_equal(obs[i], first[0])
    _, rew, te, tr, _ = env.step(np.zeros(env.action_space.shape))
    assert not np.any((te | tr)[done]) and np.all(env.lengths[done] == 1)


def test_gymnasium_vector_wrappers_apply():
    # float32 observations, as the D4MORL datasets store them, are one wrapper away.
    with warnings.catch_warnings():
        # The wrapper's own note that it casts the bounds (±inf) to float32.
        warnings.filterwarnings("ignore", message=".*precision lowered by casting to float32")
        env = gym.wrappers.vector.DtypeObservation(envs.make("MO-HalfCheetah-v2", num_envs=N), np.float32)
    obs, _ = env.reset(seed=0)
    assert obs.dtype == np.float32 and obs in env.observation_space
    assert env.single_observation_space.dtype == np.float32
    obs, *_ = env.step(env.action_space.sample())
    assert obs.dtype == np.float32 and obs in env.observation_space
    clipped = gym.wrappers.vector.ClipAction(envs.make("MO-PointMass", num_envs=N))
    clipped.reset(seed=0)
    clipped.step(np.full(clipped.action_space.shape, 100.0))
