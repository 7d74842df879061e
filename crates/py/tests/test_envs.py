"""The vector env steps exactly as the single-environment interface does."""

import numpy as np
import pytest

import diffmorl
from diffmorl import envs

TASKS = ["MO-LQR-2obj", "MO-PointMass", "MO-HalfCheetah-v2", "MO-Hopper-v2", "MO-Hopper-v3"]


def random_actions(env, steps, rng):
    lo, hi = env.single_action_space.low, env.single_action_space.high
    return rng.uniform(1.3 * lo, 1.3 * hi, size=(steps, env.num_envs, lo.shape[0]))


@pytest.mark.parametrize("task", TASKS)
def test_vector_env_equals_single_env_rollouts(task):
    n, steps = 7, 60
    env = envs.make(task, num_envs=n, autoreset_mode="disabled")
    rng = np.random.default_rng(0)
    actions = random_actions(env, steps, rng)
    obs, info = env.reset(seed=100)
    assert obs.shape == (n, env.single_observation_space.shape[0]) and info == {}
    assert env.episode_seeds == [100 + i for i in range(n)]
    trace = [obs]
    rewards, terms, truncs = [], [], []
    for t in range(steps):
        o, r, te, tr, _ = env.step(actions[t])
        trace.append(o), rewards.append(r), terms.append(te), truncs.append(tr)
    for i in range(n):
        ref_obs, ref_rew, ref_te, ref_tr = envs.single_rollout(task, 100 + i, actions[:, i])
        k = len(ref_rew)
        np.testing.assert_array_equal(np.array(trace)[: k + 1, i], ref_obs)
        np.testing.assert_array_equal(np.array(rewards)[:k, i], ref_rew)
        np.testing.assert_array_equal(np.array(terms)[:k, i], ref_te)
        np.testing.assert_array_equal(np.array(truncs)[:k, i], ref_tr)
        # Disabled autoreset: a finished copy stays as it ended and earns nothing.
        if k < steps:
            assert np.all(np.array(rewards)[k:, i] == 0)
            np.testing.assert_array_equal(np.array(trace)[k:, i], np.tile(ref_obs[-1], (steps + 1 - k, 1)))
        np.testing.assert_allclose(env.returns[i], ref_rew.sum(0), rtol=1e-12)


def test_next_step_autoreset_follows_gymnasium():
    # MO-Hopper-v2 falls within a few dozen steps under large random actions.
    env = envs.make("MO-Hopper-v2", num_envs=4)
    rng = np.random.default_rng(1)
    obs, _ = env.reset(seed=7)
    ended_at = {}
    for t in range(400):
        a = rng.uniform(-1, 1, size=(4, 3))
        seeds_before = env.episode_seeds
        obs, r, te, tr, _ = env.step(a)
        for i in range(4):
            if i in ended_at and ended_at[i] == t - 1:
                # The step after the end resets: fresh first observation, reward 0, no flags.
                assert not te[i] and not tr[i] and np.all(r[i] == 0)
                assert env.episode_seeds[i] != seeds_before[i]
                first, *_ = envs.single_rollout("MO-Hopper-v2", env.episode_seeds[i], np.zeros((0, 3)))
                np.testing.assert_array_equal(obs[i], first[0])
                assert env.lengths[i] == 0
            if te[i] or tr[i]:
                ended_at[i] = t
    assert len(ended_at) == 4


def test_same_seed_same_numbers_and_spaces():
    a = envs.make("MO-Walker2d-v2", num_envs=3)
    b = envs.make("MO-Walker2d-v2", num_envs=3)
    assert a.reward_space.shape == (3, 2) and a.single_action_space.shape == (6,)
    assert a.action_space.shape == (3, 6) and a.single_observation_space.shape == (17,)
    oa, _ = a.reset(seed=3)
    ob, _ = b.reset(seed=3)
    np.testing.assert_array_equal(oa, ob)
    rng = np.random.default_rng(2)
    for _ in range(20):
        act = rng.uniform(-1, 1, size=(3, 6))
        ra, rb = a.step(act), b.step(act)
        for x, y in zip(ra[:4], rb[:4]):
            np.testing.assert_array_equal(x, y)
    # reset(seed=None) continues each copy's own stream: new episodes, reproducibly.
    na, _ = a.reset()
    nb, _ = b.reset()
    np.testing.assert_array_equal(na, nb)
    assert not np.array_equal(na, oa)


def test_reset_mask_and_errors():
    env = envs.make("MO-PointMass", num_envs=3)
    obs0, _ = env.reset(seed=[5, 6, 7])
    env.step(np.full((3, env.single_action_space.shape[0]), 0.5))
    moved, _ = env.reset(options={"reset_mask": [False, True, False]}, seed=[0, 6, 0])
    np.testing.assert_array_equal(moved[1], obs0[1])
    assert not np.array_equal(moved[0], obs0[0])
    with pytest.raises(diffmorl.DiffmorlError, match=r"actions: has shape \[2, 2\], expected \(num_envs, act_dim\) = \(3, 2\)"):
        env.step(np.zeros((2, 2)))
    with pytest.raises(diffmorl.DiffmorlError, match="seed has 2 entries"):
        env.reset(seed=[1, 2])
    with pytest.raises(diffmorl.DiffmorlError, match="MO-NoSuchTask"):
        envs.make("MO-NoSuchTask")
    with pytest.raises(diffmorl.DiffmorlError, match="autoreset_mode 'sometimes'"):
        envs.make("MO-PointMass", autoreset_mode="sometimes")
    assert "MO-Hopper-v3" in envs.ids() and not any(i.startswith("mo-") for i in envs.ids())


def test_counts_seeds_and_actions_out_of_range_are_diffmorl_errors():
    # Once an OverflowError (-1, 2**70), a silent truncation (2.5 → 2) and NaN
    # observations after NaN actions.
    for bad, match in [
        (dict(num_envs=-1), r"num_envs = -1: expected a whole number in \[1, "),
        (dict(num_envs=0), r"num_envs = 0: expected a whole number in \[1, "),
        (dict(num_envs=2.5), r"num_envs = 2.5: expected a whole number"),
        (dict(num_envs="3"), r"num_envs = '3': expected a whole number"),
        (dict(seed=2**70), r"seed = 1180591620717411303424: expected a whole number in \[0, "),
        (dict(seed=-1), r"seed = -1"),
    ]:
        with pytest.raises(diffmorl.DiffmorlError, match=match):
            envs.make("MO-PointMass", **bad)
    assert envs.make("MO-PointMass", num_envs=np.int64(2), seed=np.uint64(2**64 - 1)).num_envs == 2
    env = envs.make("MO-PointMass", num_envs=2)
    env.reset(seed=0)
    with pytest.raises(diffmorl.DiffmorlError, match=r"seed = 2.5"):
        env.reset(seed=[1, 2.5])
    actions = np.zeros((2, env.single_action_space.shape[0]))
    actions[1, 0] = np.nan
    with pytest.raises(diffmorl.DiffmorlError, match=r"actions: row 1, column 0 is NaN; expected finite numbers"):
        env.step(actions)
    actions[1, 0] = np.inf
    with pytest.raises(diffmorl.DiffmorlError, match=r"row 1, column 0 is inf"):
        env.step(actions)
    with pytest.raises(diffmorl.DiffmorlError, match=r"count = 2.5"):
        diffmorl.preference_grid(2, 2.5)
    with pytest.raises(diffmorl.DiffmorlError, match=r"n = -1"):
        diffmorl.evaluation_seeds(0, -1)


def test_gymnasium_style_spec_and_keyword_only_reset():
    env = envs.make("MO-LQR-2obj", num_envs=2)
    assert env.spec.id == "MO-LQR-2obj" and env.spec.max_episode_steps == env.max_episode_steps
    # Gymnasium's AutoresetMode member (diffmorl's stand-in without gymnasium), as gymnasium's
    # wrappers require; the mode the environment implements.
    assert env.metadata["autoreset_mode"] is envs.AutoresetMode.NEXT_STEP
    disabled = envs.make("MO-LQR-2obj", autoreset_mode="disabled")
    assert disabled.metadata["autoreset_mode"] is envs.AutoresetMode.DISABLED
    assert envs.make("MO-LQR-2obj", autoreset_mode=envs.AutoresetMode.DISABLED).metadata == disabled.metadata
    with pytest.raises(diffmorl.DiffmorlError, match="autoreset_mode 'SameStep'"):
        envs.make("MO-LQR-2obj", autoreset_mode=envs.AutoresetMode.SAME_STEP)
    with pytest.raises(TypeError):
        env.reset(0)  # Gymnasium's reset takes seed and options by keyword only
    obs, info = env.reset(seed=0)
    assert obs.shape[0] == 2 and info == {}
