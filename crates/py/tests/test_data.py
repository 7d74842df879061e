"""Datasets from Python equal what pickle.load and the Rust readers see."""

import os
import pickle

import numpy as np
import pytest

import diffmorl


def d4morl_trajectories(rng, n=5, obs_dim=3, act_dim=2, n_obj=2, dtype=np.float64):
    """PEDA-layout trajectories as D4MORL's collector writes them (float64, extra keys)."""
    out = []
    for i in range(n):
        t = 4 + i
        w = rng.dirichlet(np.ones(n_obj))
        term = np.zeros(t, dtype=bool)
        term[-1] = True
        rew = rng.normal(size=(t, n_obj))
        out.append({
            "observations": rng.normal(size=(t, obs_dim)).astype(dtype),
            "next_observations": rng.normal(size=(t, obs_dim)).astype(dtype),
            "actions": rng.uniform(-1, 1, size=(t, act_dim)).astype(dtype),
            "preference": np.tile(w, (t, 1)),
            "terminals": term,
            "raw_rewards": rew,
            "rewards": rew @ w,  # PEDA's derived key: ignored
        })
    return out


def test_pickle_from_python_reads_as_pickle_load_sees_it(tmp_path):
    rng = np.random.default_rng(0)
    trajs = d4morl_trajectories(rng)
    path = tmp_path / "peda.pkl"
    with open(path, "wb") as f:
        pickle.dump(trajs, f)
    d = diffmorl.load_dataset(path)
    assert len(d) == len(trajs) and d.obs_dim == 3 and d.act_dim == 2 and d.n_objectives == 2
    assert d.n_steps == sum(len(t["terminals"]) for t in trajs)
    # The flat view: observations and actions stored as float32, rewards and ω as float64.
    cat = lambda k: np.concatenate([t[k] for t in trajs])
    assert d.observations.dtype == np.float32
    np.testing.assert_array_equal(d.observations, cat("observations").astype(np.float32))
    np.testing.assert_array_equal(d.next_observations, cat("next_observations").astype(np.float32))
    np.testing.assert_array_equal(d.actions, cat("actions").astype(np.float32))
    np.testing.assert_array_equal(d.raw_rewards, cat("raw_rewards"))
    np.testing.assert_array_equal(d.terminals, cat("terminals"))
    np.testing.assert_array_equal(d.preferences, np.array([t["preference"][0] for t in trajs]))
    np.testing.assert_array_equal(np.diff(d.offsets), [len(t["terminals"]) for t in trajs])
    np.testing.assert_allclose(d.returns(), np.array([t["raw_rewards"].sum(0) for t in trajs]), rtol=1e-12)
    # The flat arrays are read-only views, not copies.
    assert not d.observations.flags.writeable
    with pytest.raises(ValueError):
        d.observations[0, 0] = 1.0


def test_written_pickle_equals_trajectories_and_pickle_load(tmp_path):
    rng = np.random.default_rng(1)
    trajs = d4morl_trajectories(rng, dtype=np.float32)
    out = tmp_path / "ours.pkl"
    diffmorl.save_dataset(trajs, out)
    with open(out, "rb") as f:
        loaded = pickle.load(f)
    ours = diffmorl.load_dataset(out).trajectories()
    assert len(loaded) == len(ours) == len(trajs)
    keys = ["observations", "next_observations", "actions", "preference", "terminals", "raw_rewards"]
    for a, b, src in zip(loaded, ours, trajs):
        assert sorted(a) == sorted(b) == sorted(keys)
        for k in keys:
            assert a[k].dtype == b[k].dtype, k
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
            np.testing.assert_array_equal(a[k], src[k], err_msg=k)
    # No silent overwrite.
    with pytest.raises(diffmorl.DiffmorlError, match="refusing to overwrite"):
        diffmorl.save_dataset(trajs, out)
    diffmorl.save_dataset(trajs, out, overwrite=True)


def test_native_format_keeps_task_and_region(tmp_path):
    rng = np.random.default_rng(2)
    trajs = d4morl_trajectories(rng, n=40, obs_dim=4, act_dim=2, n_obj=2)
    d = diffmorl.dataset_from_trajectories(trajs, env_id="MO-PointMass")
    assert d.env_id == "MO-PointMass"
    inc = diffmorl.make_incomplete(d, centres=[[0.5, 0.5]], radii=[0.1])
    prefs = d.preferences
    inside = np.abs(prefs - [0.5, 0.5]).sum(1) <= 0.1 * 2
    assert inside.any() and not inside.all()
    np.testing.assert_array_equal(inc.preferences, prefs[~inside])
    path = tmp_path / "inc.safetensors"
    diffmorl.save_dataset(inc, path)
    back = diffmorl.load_dataset(path)
    assert back.env_id == "MO-PointMass" and back.lacking_region == [([0.5, 0.5], 0.1)]
    for k in ["observations", "actions", "raw_rewards", "terminals", "preferences", "offsets"]:
        np.testing.assert_array_equal(getattr(back, k), getattr(inc, k), err_msg=k)


def test_stats_match_the_metrics():
    rng = np.random.default_rng(3)
    d = diffmorl.dataset_from_trajectories(d4morl_trajectories(rng, n=30))
    s = diffmorl.stats(d, reference=[-10.0, -10.0])
    returns = d.returns()
    assert s["n_trajectories"] == 30 and s["hv_reference"] == [-10.0, -10.0]
    assert s["hv"] == pytest.approx(diffmorl.metrics.hypervolume(returns, [-10.0, -10.0]), rel=1e-12)
    assert s["n_nondominated"] == len(diffmorl.metrics.non_dominated(returns))
    np.testing.assert_allclose(s["r_max"], returns.max(0), rtol=1e-12)


@pytest.mark.skipif(not os.environ.get("DIFFMORL_PGMORL"), reason="DIFFMORL_PGMORL (D4MORL's PGMORL policies) not set")
def test_generate_matches_the_command_line(tmp_path, cli):
    d = diffmorl.generate("MO-Swimmer-v2", "expert", "uniform", trajectories=3, seed=4)
    out = tmp_path / "cli.safetensors"
    cli("dataset", "generate", "--env", "MO-Swimmer-v2", "--trajectories", 3, "--seed", 4, "--out", out)
    c = diffmorl.load_dataset(out)
    for k in ["observations", "actions", "raw_rewards", "preferences"]:
        np.testing.assert_array_equal(getattr(d, k), getattr(c, k), err_msg=k)


def test_bad_input_is_a_one_line_error(tmp_path):
    rng = np.random.default_rng(5)
    trajs = d4morl_trajectories(rng, n=3)
    del trajs[1]["actions"]
    with pytest.raises(diffmorl.DiffmorlError, match=r"trajectory 1, field 'actions': is missing"):
        diffmorl.dataset_from_trajectories(trajs)
    trajs = d4morl_trajectories(rng, n=2)
    trajs[0]["actions"] = trajs[0]["actions"][:-1]
    with pytest.raises(diffmorl.DiffmorlError, match=r"trajectory 0, field '\w+'"):
        diffmorl.dataset_from_trajectories(trajs)
    with pytest.raises(diffmorl.DiffmorlError, match="expected .safetensors"):
        diffmorl.load_dataset(tmp_path / "data.csv")
    bad = tmp_path / "bad.pkl"
    bad.write_bytes(b"not a pickle")
    with pytest.raises(diffmorl.DiffmorlError, match="bad.pkl"):
        diffmorl.load_dataset(bad)
    with pytest.raises(diffmorl.DiffmorlError, match="MO-NoSuchTask"):
        diffmorl.dataset_from_trajectories(d4morl_trajectories(rng, n=2), env_id="MO-NoSuchTask")


def test_huge_counts_are_an_error_not_an_abort():
    # Each once aborted the interpreter (SIGABRT on a failed allocation) or grew until
    # killed; now each is a DiffmorlError naming the request.
    with pytest.raises(diffmorl.DiffmorlError, match="grid of 1000000000000 preferences"):
        diffmorl.preference_grid(2, 10**12)
    with pytest.raises(diffmorl.DiffmorlError, match="n = 1000000000000 seeds"):
        diffmorl.evaluation_seeds(0, 10**12)
    with pytest.raises(diffmorl.DiffmorlError, match="num_envs = 100000000 copies"):
        diffmorl.envs.make("MO-LQR-2obj", num_envs=10**8)
    assert diffmorl.preference_grid(2, 5).shape == (5, 2)
