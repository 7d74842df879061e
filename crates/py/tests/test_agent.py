"""A trained agent loaded from Python acts as `diffmorl eval` does, in one libtorch."""

import csv
import os

import numpy as np
import pytest

import diffmorl


@pytest.fixture(scope="module")
def runs(tmp_path_factory, cli):
    """Tiny MO-LQR runs of DiffMORL, BC(P) and MODT(P) (MODT tracks returns-to-go, so its
    loop needs `observe`), each evaluated by the command line on 11 preferences, seed 3."""
    root = tmp_path_factory.mktemp("agents")
    data = root / "lqr.safetensors"
    cli("dataset", "collect", "--env", "MO-LQR-2obj", "--trajectories", 100, "--out", data)
    out = {}
    for algo in ["diffmorl", "bc", "modt"]:
        run, ev = root / f"run-{algo}", root / f"eval-{algo}"
        cli("train", "--env", "MO-LQR-2obj", "--algo", algo, "--dataset", data,
            "--set", "train_steps=30", "--out", run)
        cli("eval", "--run", run, "--prefs", 11, "--seeds", 1, "--seed", 3, "--out", ev)
        with open(ev / "returns.csv") as f:
            rows = list(csv.DictReader(f))
        returns = np.array([[float(r["return_regulate_x0"]), float(r["return_regulate_x1"])] for r in rows])
        out[algo] = (run, returns)
    return out


def evaluate(agent, prefs, seed):
    """The loop of `diffmorl eval`: one episode per preference, acting for the running ones."""
    n = len(prefs)
    env = diffmorl.envs.make(agent.env_id, num_envs=n, autoreset_mode="disabled")
    env_seeds, agent_seed = diffmorl.evaluation_seeds(seed, n)
    obs, _ = env.reset(seed=env_seeds)
    agent.reset(prefs, seed=agent_seed)
    done = np.zeros(n, dtype=bool)
    first = None
    while not done.all():
        active = np.flatnonzero(~done)
        act = agent.act(obs[active], active=active)
        first = act if first is None else first
        actions = np.zeros((n, agent.act_dim))
        actions[active] = act
        obs, rew, term, trunc, _ = env.step(actions)
        agent.observe(rew[active], active=active)
        done |= term | trunc
    return env.returns, first


@pytest.mark.parametrize("algo", ["diffmorl", "bc", "modt"])
def test_load_agent_reproduces_the_command_line_evaluation(runs, algo):
    run, cli_returns = runs[algo]
    agent = diffmorl.load_agent(run, threads=1)
    assert agent.env_id == "MO-LQR-2obj" and agent.algo == algo
    prefs = diffmorl.preference_grid(2, 11)
    returns, first = evaluate(agent, prefs, seed=3)
    assert first.shape == (11, agent.act_dim)
    np.testing.assert_array_equal(returns, cli_returns)
    # act(observations, preferences) starts the batch itself.
    again = diffmorl.load_agent(run, threads=1)
    env = diffmorl.envs.make("MO-LQR-2obj", num_envs=11)
    env_seeds, agent_seed = diffmorl.evaluation_seeds(3, 11)
    obs, _ = env.reset(seed=env_seeds)
    again.reset(prefs[:1], seed=agent_seed)
    again._seed = agent_seed
    np.testing.assert_array_equal(again.act(obs, prefs), first)


def test_load_agent_takes_the_command_lines_conditioning(runs, cli, tmp_path):
    # DiffMORL's planning-time conditioning (support, return target) set from Python gives
    # the returns of `diffmorl eval` with the same options.
    run = runs["diffmorl"][0]
    ev = tmp_path / "eval"
    cli("eval", "--run", run, "--prefs", 11, "--seeds", 1, "--seed", 3,
        "--support", "extrapolate", "--return-target", "front", "--out", ev)
    with open(ev / "returns.csv") as f:
        rows = list(csv.DictReader(f))
    expected = np.array([[float(r["return_regulate_x0"]), float(r["return_regulate_x1"])] for r in rows])
    agent = diffmorl.load_agent(run, threads=1, support="extrapolate", return_target="front")
    returns, _ = evaluate(agent, diffmorl.preference_grid(2, 11), seed=3)
    np.testing.assert_array_equal(returns, expected)
    # The run's own conditioning plans otherwise (the front target is not ω ⊙ 1).
    default, _ = evaluate(diffmorl.load_agent(run, threads=1), diffmorl.preference_grid(2, 11), seed=3)
    assert not np.array_equal(default, expected)
    with pytest.raises(diffmorl.DiffmorlError, match="sideways"):
        diffmorl.load_agent(run, support="sideways")
    with pytest.raises(diffmorl.DiffmorlError, match="margin"):
        diffmorl.load_agent(run, support="nearest:-1")


def test_one_libtorch_in_the_process(runs):
    # torch first, as a user's script would; the project's own venv holds libtorch only
    # (torch --no-deps), so this runs where a complete torch is installed (see
    # scripts/python-test.sh).
    torch = pytest.importorskip("torch", exc_type=ImportError)

    diffmorl.load_agent(runs["bc"][0])
    with open("/proc/self/maps") as f:
        libs = {os.path.realpath(line.split()[-1]) for line in f if "libtorch_cpu.so" in line}
    assert len(libs) == 1, libs
    assert torch.ones(2).sum().item() == 2.0


def test_agent_errors(runs):
    agent = diffmorl.load_agent(runs["bc"][0])
    with pytest.raises(diffmorl.DiffmorlError, match="call reset"):
        agent.act(np.zeros((1, agent.obs_dim)))
    agent.reset(diffmorl.preference_grid(2, 3))
    with pytest.raises(diffmorl.DiffmorlError, match=r"observations: has shape \[3, 1\]"):
        agent.act(np.zeros((3, 1)))
    with pytest.raises(diffmorl.DiffmorlError, match="active: index 5 is out of range"):
        agent.act(np.zeros((1, agent.obs_dim)), active=[5])
    with pytest.raises(diffmorl.DiffmorlError, match="preferences: row 0"):
        agent.reset([[0.7, 0.7]])
    with pytest.raises(diffmorl.DiffmorlError, match="no-such-run"):
        diffmorl.load_agent("no-such-run")


def test_the_readme_example_runs(runs, tmp_path, cli):
    import pathlib
    import subprocess
    import sys

    example = pathlib.Path(__file__).resolve().parents[1] / "examples" / "evaluate.py"
    run = runs["diffmorl"][0]
    data = tmp_path / "data.pkl"
    cli("dataset", "collect", "--env", "MO-LQR-2obj", "--trajectories", 50, "--out", data)
    out = subprocess.run([sys.executable, str(example), str(data), str(run)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    # The printed numbers are the metrics of the same evaluation done here.
    agent = diffmorl.load_agent(run)
    prefs = diffmorl.preference_grid(2, 101)
    env = diffmorl.envs.make(agent.env_id, num_envs=101, autoreset_mode="disabled")
    obs, _ = env.reset(seed=0)
    agent.reset(prefs, seed=0)
    done = np.zeros(101, dtype=bool)
    while not done.all():
        live = np.flatnonzero(~done)
        a = np.zeros((101, agent.act_dim))
        a[live] = agent.act(obs[live], active=live)
        obs, r, te, tr, _ = env.step(a)
        agent.observe(r[live], active=live)
        done |= te | tr
    hv = diffmorl.metrics.hypervolume(env.returns, env.hv_reference)
    eum = diffmorl.metrics.expected_utility(env.returns, prefs)
    assert f"agent HV {hv:.6g}" in out.stdout and f"EUM {eum:.6g}" in out.stdout, out.stdout
    behaviour = diffmorl.metrics.hypervolume(diffmorl.load_dataset(data).returns(), env.hv_reference)
    assert f"behaviour HV {behaviour:.6g}" in out.stdout


def test_an_agent_used_on_another_thread_is_a_diffmorl_error(runs):
    import threading

    agent = diffmorl.load_agent(runs["bc"][0])
    agent.reset(diffmorl.preference_grid(2, 3))
    caught = []

    def use():
        try:
            agent.act(np.zeros((3, agent.obs_dim)))
        except BaseException as e:  # noqa: BLE001 - the test records whatever is raised
            caught.append(e)
        caught.append(repr(agent))

    t = threading.Thread(target=use)
    t.start()
    t.join()
    assert isinstance(caught[0], diffmorl.DiffmorlError), repr(caught[0])
    assert "loaded on another thread" in str(caught[0])
    assert "another thread" in caught[1]
    # On its own thread it still acts.
    assert agent.act(np.zeros((3, agent.obs_dim))).shape == (3, agent.act_dim)
