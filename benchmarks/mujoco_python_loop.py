#!/usr/bin/env python3
"""Python reference loop for the MuJoCo multi-objective tasks (D4MORL / PGMORL environments).

This is the comparison loop for ``diffmorl bench env`` and ``diffmorl bench generate`` in
BENCHMARKS.md: the same tasks, stepped from Python with the official ``mujoco`` bindings and
numpy, on the same machine and in the same run as the Rust numbers. It measures, per task:

* ``env_steps_per_s``: one environment with the behaviour policy in the loop (the PGMORL actor,
  mean(tanh(l1(tanh(l0(z))))) on the normalised observation, in float64 numpy per step),
  episodes of at most 500 env steps run back to back (reset, with noise, on termination or at
  500 steps), for ``--steps`` env steps, timed with ``time.perf_counter``. Resets are inside the
  timed region.
* ``raw_env_steps_per_s``: the same loop with a constant zero action instead of the policy, i.e.
  physics (``frame_skip`` calls of ``mj_step``) plus the observation / objective / termination
  code only.
* ``trajectories_per_s`` (MO-HalfCheetah-v2, or the envs given by ``--gen-env``): expert
  generation as D4MORL does it: for each of ``--trajectories`` episodes, sample a preference
  from a flat Dirichlet, pick the PGMORL policy whose normalised objective vector
  ``objs / objs.sum()`` is nearest in squared error, reset with noise, roll the deterministic
  policy out for one full episode (<= 500 steps), recording observations, actions and raw
  (vector) rewards in Python lists, converted to numpy arrays at the end of each trajectory.

It also prints the mean return vector (and mean length) of the completed policy episodes of the
``env_steps_per_s`` loop as a sanity check.

Inputs (read-only): the published reference models in ``--models`` (default
``$DIFFMORL_MUJOCO_MODELS``: ``half_cheetah.xml``, ``ant.xml``, ``hopper.mj3.xml``,
``walker2d.mj3.xml``, ``swimmer.mj3.xml``) and the behaviour policies in ``--policies`` (default
``$DIFFMORL_PGMORL``: <ENV_ID>.safetensors (parsed by hand below: no safetensors or
torch package is needed). Only numpy and mujoco are required; everything runs on one thread.

Example (from the repository root)::

    .venv/bin/python benchmarks/mujoco_python_loop.py --steps 20000 --trajectories 50 \\
        --json /tmp/mujoco_python_loop.json

Options: ``--envs ID [ID ...]`` (subset), ``--policy P`` (default 0), ``--steps N`` (default
20000), ``--trajectories K`` (default 50), ``--gen-env ID [ID ...]`` (default
MO-HalfCheetah-v2), ``--seed S`` (numpy ``default_rng``), ``--models DIR``, ``--policies DIR``,
``--json PATH``.

Note: MuJoCo writes a ``settotalmass`` deprecation warning for half_cheetah.xml to
``MUJOCO_LOG.TXT`` in the working directory.
"""

import argparse
import json
import math
import os
import struct
import sys
import time

import mujoco
import numpy as np

MODELS_DIR = os.environ.get("DIFFMORL_MUJOCO_MODELS")
POLICIES_DIR = os.environ.get("DIFFMORL_PGMORL")
MAX_EPISODE_STEPS = 500


# --------------------------------------------------------------------------------------------
# safetensors
# --------------------------------------------------------------------------------------------

_DTYPES = {"F32": "<f4", "F64": "<f8", "F16": "<f2", "I64": "<i8", "I32": "<i4"}


def load_safetensors(path):
    """Returns ({name: float64 ndarray}, metadata dict)."""
    with open(path, "rb") as f:
        raw = f.read()
    (n,) = struct.unpack("<Q", raw[:8])
    header = json.loads(raw[8:8 + n].decode("utf-8"))
    meta = header.pop("__metadata__", {}) or {}
    base = 8 + n
    out = {}
    for name, info in header.items():
        begin, end = info["data_offsets"]
        dt = np.dtype(_DTYPES[info["dtype"]])
        arr = np.frombuffer(raw, dtype=dt, count=(end - begin) // dt.itemsize, offset=base + begin)
        out[name] = arr.reshape(info["shape"]).astype(np.float64)
    return out, meta


class PolicySet:
    """All PGMORL actors of one task, stacked, in float64."""

    def __init__(self, path):
        t, self.meta = load_safetensors(path)
        self.w0, self.b0 = t["l0.weight"], t["l0.bias"]
        self.w1, self.b1 = t["l1.weight"], t["l1.bias"]
        self.wm, self.bm = t["mean.weight"], t["mean.bias"]
        self.obs_mean = t["obs_mean"]
        self.obs_std = np.sqrt(t["obs_var"] + 1e-8)
        self.objs = t["objs"]
        self.n = self.objs.shape[0]
        self.obs_dim = self.w0.shape[2]
        self.act_dim = self.wm.shape[1]
        self.objs_normalised = self.objs / self.objs.sum(axis=1, keepdims=True)

    def policy(self, p):
        return Policy(self, p)

    def nearest(self, w):
        return int(np.argmin(((self.objs_normalised - w) ** 2).sum(axis=1)))


class Policy:
    def __init__(self, s, p):
        self.w0, self.b0 = s.w0[p], s.b0[p]
        self.w1, self.b1 = s.w1[p], s.b1[p]
        self.wm, self.bm = s.wm[p], s.bm[p]
        self.mean, self.std = s.obs_mean[p], s.obs_std[p]

    def __call__(self, obs):
        z = np.clip((obs - self.mean) / self.std, -10.0, 10.0)
        h = np.tanh(self.w0 @ z + self.b0)
        h = np.tanh(self.w1 @ h + self.b1)
        return self.wm @ h + self.bm


# --------------------------------------------------------------------------------------------
# tasks
# --------------------------------------------------------------------------------------------

class MujocoTask:
    env_id = None
    xml = None
    frame_skip = None
    act_lo = -1.0
    act_hi = 1.0

    def __init__(self, models_dir, rng):
        self.model = mujoco.MjModel.from_xml_path(os.path.join(models_dir, self.xml))
        self.data = mujoco.MjData(self.model)
        self.rng = rng
        self.dt = self.model.opt.timestep * self.frame_skip
        self.init_qpos = self.model.qpos0.copy()
        self.init_qvel = np.zeros(self.model.nv)
        self.nq, self.nv = self.model.nq, self.model.nv
        self.act_dim = self.model.nu
        self.act_lo = np.broadcast_to(np.asarray(self.act_lo, dtype=np.float64), (self.act_dim,))
        self.act_hi = np.broadcast_to(np.asarray(self.act_hi, dtype=np.float64), (self.act_dim,))

    # physics --------------------------------------------------------------------------------
    def do_simulation(self, a):
        self.data.ctrl[:] = a
        # equivalent to calling mujoco.mj_step frame_skip times (the loop runs in C)
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)

    def reset(self):
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.reset_noise()
        mujoco.mj_forward(m, d)
        return self.obs()

    def reset_noise(self):  # uniform qpos and qvel noise (Hopper, Walker2d, Swimmer)
        r = self.rng
        self.data.qpos[:] = self.init_qpos + r.uniform(-1e-3, 1e-3, self.nq)
        self.data.qvel[:] = self.init_qvel + r.uniform(-1e-3, 1e-3, self.nv)

    def position(self):
        return self.data.qpos[0]

    def step(self, action):
        """Returns (obs, reward vector, terminated)."""
        a = np.clip(action, self.act_lo, self.act_hi)
        before = self.position()
        self.do_simulation(a)
        after = self.position()
        return self.obs(), self.rewards(a, before, after), self.terminated()


class HalfCheetah(MujocoTask):
    env_id = "MO-HalfCheetah-v2"
    xml = "half_cheetah.xml"
    frame_skip = 5
    n_obj = 2
    MAX_ANGLE = 50.0 * math.pi / 180.0

    def reset_noise(self):
        r = self.rng
        self.data.qpos[:] = self.init_qpos + r.uniform(-1e-3, 1e-3, self.nq)
        self.data.qvel[:] = self.init_qvel + 1e-3 * r.standard_normal(self.nv)

    def obs(self):
        return np.concatenate([self.data.qpos[1:], self.data.qvel])

    def rewards(self, a, before, after):
        run = min(4.0, (after - before) / self.dt) + 1.0
        energy = 5.0 - float(np.square(a).sum())
        return np.array([run, energy])

    def terminated(self):
        return abs(self.data.qpos[2]) >= self.MAX_ANGLE


class HopperV2(MujocoTask):
    env_id = "MO-Hopper-v2"
    xml = "hopper.mj3.xml"
    frame_skip = 5
    n_obj = 2
    act_lo = [-2.0, -2.0, -4.0]
    act_hi = [2.0, 2.0, 4.0]
    HALF_PI = math.pi / 2.0

    def reset_noise(self):
        super().reset_noise()
        self.data.qpos[1] = self.init_qpos[1]

    def obs(self):
        return np.concatenate([self.data.qpos[1:], np.clip(self.data.qvel, -10.0, 10.0)])

    def rewards(self, a, before, after):
        o = 1.0 - 2e-4 * float(np.square(a).sum())
        run = 1.5 * (after - before) / self.dt + o
        jump = 12.0 * (self.data.qpos[1] - 1.25) + o
        return np.array([run, jump])

    def terminated(self):
        state = np.concatenate([self.data.qpos, self.data.qvel])
        healthy = state[1] > 0.4 and bool((np.abs(state[2:6]) < self.HALF_PI).all())
        return not healthy


class HopperV3(HopperV2):
    env_id = "MO-Hopper-v3"
    n_obj = 3

    def rewards(self, a, before, after):
        run = 1.5 * (after - before) / self.dt + 1.0
        jump = 12.0 * (self.data.qpos[1] - 1.25) + 1.0
        energy = 5.0 - float(np.square(a).sum())
        return np.array([run, jump, energy])


class Walker2d(MujocoTask):
    env_id = "MO-Walker2d-v2"
    xml = "walker2d.mj3.xml"
    frame_skip = 4
    n_obj = 2

    def obs(self):
        return np.concatenate([self.data.qpos[1:], np.clip(self.data.qvel, -10.0, 10.0)])

    def rewards(self, a, before, after):
        run = (after - before) / self.dt + 1.0
        energy = 5.0 - float(np.square(a).sum())
        return np.array([run, energy])

    def terminated(self):
        h, ang = self.data.qpos[1], self.data.qpos[2]
        return not (0.8 < h < 2.0 and -1.0 < ang < 1.0)


class Ant(MujocoTask):
    env_id = "MO-Ant-v2"
    xml = "ant.xml"
    frame_skip = 5
    n_obj = 2

    def __init__(self, models_dir, rng):
        super().__init__(models_dir, rng)
        self.torso = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, "torso")

    def reset_noise(self):
        r = self.rng
        self.data.qpos[:] = self.init_qpos + r.uniform(-1e-3, 1e-3, self.nq)
        self.data.qvel[:] = self.init_qvel + 1e-3 * r.standard_normal(self.nv)

    def position(self):
        return self.data.xipos[self.torso, :2].copy()

    def obs(self):
        return np.concatenate([self.data.qpos[2:], self.data.qvel])

    def rewards(self, a, before, after):
        o = 1.0 - 0.5 * float(np.square(a).sum())
        v = (after - before) / self.dt
        return np.array([v[0] + o, v[1] + o])

    def terminated(self):
        return not (np.isfinite(self.data.qpos).all() and np.isfinite(self.data.qvel).all())


class Swimmer(MujocoTask):
    env_id = "MO-Swimmer-v2"
    xml = "swimmer.mj3.xml"
    frame_skip = 4
    n_obj = 2

    def obs(self):
        return np.concatenate([self.data.qpos[2:], self.data.qvel])

    def rewards(self, a, before, after):
        run = (after - before) / self.dt
        energy = 0.3 - 0.15 * float(np.square(a).sum())
        return np.array([run, energy])

    def terminated(self):
        return False


TASKS = {t.env_id: t for t in (HalfCheetah, HopperV2, HopperV3, Walker2d, Ant, Swimmer)}


# --------------------------------------------------------------------------------------------
# measurements
# --------------------------------------------------------------------------------------------

def run_steps(env, act, n_steps):
    """n_steps env steps, episodes back to back. act: obs -> action. Returns (seconds,
    completed-episode returns, completed-episode lengths)."""
    returns, lengths = [], []
    t0 = time.perf_counter()
    obs = env.reset()
    ret = np.zeros(env.n_obj)
    t = 0
    for _ in range(n_steps):
        obs, r, term = env.step(act(obs))
        ret += r
        t += 1
        if term or t >= MAX_EPISODE_STEPS:
            returns.append(ret)
            lengths.append(t)
            obs = env.reset()
            ret = np.zeros(env.n_obj)
            t = 0
    dt = time.perf_counter() - t0
    return dt, returns, lengths


def generate(env, pols, k, rng):
    """D4MORL-style expert generation of k trajectories. Returns (seconds, trajectories)."""
    trajs = []
    t0 = time.perf_counter()
    for _ in range(k):
        w = rng.dirichlet(np.ones(env.n_obj))
        p = pols.nearest(w)
        pi = pols.policy(p)
        observations, actions, raw_rewards, terminals = [], [], [], []
        obs = env.reset()
        for t in range(MAX_EPISODE_STEPS):
            a = pi(obs)
            next_obs, r, term = env.step(a)
            observations.append(obs)
            actions.append(a)
            raw_rewards.append(r)
            terminals.append(term)
            obs = next_obs
            if term:
                break
        trajs.append({
            "preference": w,
            "policy": p,
            "observations": np.array(observations),
            "actions": np.array(actions),
            "raw_rewards": np.array(raw_rewards),
            "terminals": np.array(terminals),
        })
    return time.perf_counter() - t0, trajs


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--envs", nargs="+", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--policy", type=int, default=0)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--trajectories", type=int, default=50)
    ap.add_argument("--gen-env", nargs="+", default=["MO-HalfCheetah-v2"], choices=list(TASKS))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--models", default=MODELS_DIR)
    ap.add_argument("--policies", default=POLICIES_DIR)
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    for flag, value, var in (("--models", args.models, "DIFFMORL_MUJOCO_MODELS"),
                             ("--policies", args.policies, "DIFFMORL_PGMORL")):
        if not value:
            ap.error(f"{flag}: pass a folder or set {var}")

    rng = np.random.default_rng(args.seed)
    envs = list(dict.fromkeys(list(args.envs) + [g for g in args.gen_env if g not in args.envs]))
    results = {}
    for env_id in envs:
        env = TASKS[env_id](args.models, rng)
        pols = PolicySet(os.path.join(args.policies, env_id + ".safetensors"))
        assert pols.act_dim == env.act_dim, (env_id, pols.act_dim, env.act_dim)
        assert pols.obs_dim == env.reset().shape[0], (env_id, pols.obs_dim)
        assert pols.objs.shape[1] == env.n_obj, (env_id, pols.objs.shape)
        res = {"obs_dim": pols.obs_dim, "act_dim": pols.act_dim, "n_obj": env.n_obj,
               "frame_skip": env.frame_skip, "dt": env.dt, "policies": pols.n}

        if env_id in args.envs:
            pi = pols.policy(args.policy)
            secs, rets, lens = run_steps(env, pi, args.steps)
            zero = np.zeros(env.act_dim)
            raw_secs, _, raw_lens = run_steps(env, lambda _obs: zero, args.steps)
            res.update({
                "steps": args.steps,
                "policy": args.policy,
                "env_steps_per_s": args.steps / secs,
                "seconds": secs,
                "raw_env_steps_per_s": args.steps / raw_secs,
                "raw_seconds": raw_secs,
                "episodes": len(rets),
                "mean_episode_length": float(np.mean(lens)) if lens else None,
                "mean_return": np.mean(rets, axis=0).tolist() if rets else None,
                "policy_objs": pols.objs[args.policy].tolist(),
                "raw_episodes": len(raw_lens),
                "raw_mean_episode_length": float(np.mean(raw_lens)) if raw_lens else None,
            })

        if env_id in args.gen_env and args.trajectories > 0:
            gsecs, trajs = generate(env, pols, args.trajectories, rng)
            gsteps = sum(len(tr["actions"]) for tr in trajs)
            res.update({
                "trajectories": args.trajectories,
                "trajectories_per_s": args.trajectories / gsecs,
                "gen_seconds": gsecs,
                "gen_env_steps": gsteps,
                "gen_env_steps_per_s": gsteps / gsecs,
                "gen_mean_length": gsteps / args.trajectories,
                "gen_mean_return": np.mean([tr["raw_rewards"].sum(axis=0) for tr in trajs],
                                           axis=0).tolist(),
            })
        results[env_id] = res

    print(f"python {sys.version.split()[0]}, mujoco {mujoco.__version__}, numpy {np.__version__}, "
          f"1 thread, policy {args.policy}, {args.steps} steps, seed {args.seed}")
    print(f"{'env':<20} {'steps/s (policy)':>17} {'steps/s (raw)':>14} {'episodes':>9} "
          f"{'mean len':>9}  mean return (policy {args.policy})")
    for env_id, r in results.items():
        if "env_steps_per_s" not in r:
            continue
        ret = ("[" + ", ".join(f"{x:.1f}" for x in r["mean_return"]) + "]"
               if r["mean_return"] is not None else "(no episode completed)")
        mlen = f"{r['mean_episode_length']:.1f}" if r["mean_episode_length"] is not None else "-"
        print(f"{env_id:<20} {r['env_steps_per_s']:>17.0f} {r['raw_env_steps_per_s']:>14.0f} "
              f"{r['episodes']:>9} {mlen:>9}  {ret}")
    for env_id, r in results.items():
        if "trajectories_per_s" not in r:
            continue
        ret = "[" + ", ".join(f"{x:.1f}" for x in r["gen_mean_return"]) + "]"
        print(f"generation {env_id}: {r['trajectories']} trajectories in {r['gen_seconds']:.2f} s "
              f"= {r['trajectories_per_s']:.2f} trajectories/s ({r['gen_env_steps_per_s']:.0f} "
              f"env steps/s, mean length {r['gen_mean_length']:.1f}, mean return {ret})")

    if args.json:
        out = {"python": sys.version.split()[0], "mujoco": mujoco.__version__,
               "numpy": np.__version__, "threads": 1, "seed": args.seed, "results": results}
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")


if __name__ == "__main__":
    main()
