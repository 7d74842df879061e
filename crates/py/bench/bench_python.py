"""Python-side benchmarks of the diffmorl package (BENCHMARKS.md, "From Python").

1. Batched environment steps per second from Python: diffmorl's VectorEnv (MuJoCo stepped
   in Rust threads) against MO-Gymnasium's mo-halfcheetah-v5 in Gymnasium's vector envs
   (MO-Gymnasium's MOSyncVectorEnv, one process, and Gymnasium's AsyncVectorEnv, one
   worker process per environment), on the same MuJoCo 3.17 build, random actions, no resets in the timed window.
2. Exact hypervolume of 501 two-objective points (and 325 three-objective ones) against
   pymoo's HV, the implementation morl-baselines calls.

Run by scripts/python-bench.sh (it prepares the environment); prints a Markdown table and
writes the numbers as JSON to the path given as the first argument, if any.
"""

import json
import os
import platform
import sys
import time

import numpy as np

import diffmorl


def best_of(f, repeats):
    """The fastest of `repeats` runs of f(), in seconds (the least disturbed one)."""
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return min(times), float(np.median(times))


def bench_diffmorl_env(n, steps, repeats):
    env = diffmorl.envs.make("MO-HalfCheetah-v2", num_envs=n, autoreset_mode="disabled")
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, n, 6))

    def run():
        env.reset(seed=0)
        for t in range(steps):
            env.step(actions[t])

    return best_of(run, repeats)


def bench_mo_gymnasium(n, steps, repeats, kind):
    import gymnasium as gym
    import mo_gymnasium as mo_gym

    if kind == "sync":
        from mo_gymnasium.wrappers.vector import MOSyncVectorEnv

        env = MOSyncVectorEnv([lambda: mo_gym.make("mo-halfcheetah-v5") for _ in range(n)])
    else:
        env = gym.vector.AsyncVectorEnv(
            [lambda: mo_gym.make("mo-halfcheetah-v5") for _ in range(n)],
            shared_memory=True,
        )
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(steps, n, 6)).astype(np.float32)

    def run():
        env.reset(seed=0)
        for t in range(steps):
            env.step(actions[t])

    out = best_of(run, repeats)
    env.close()
    return out


def bench_hv(repeats):
    from pymoo.indicators.hv import HV

    rows = []
    rng = np.random.default_rng(1)
    for d, n in [(2, 501), (3, 325)]:
        # A concave front: every point non-dominated, as a good evaluation's returns are.
        x = np.abs(rng.normal(size=(n, d)))
        pts = x / np.linalg.norm(x, axis=1, keepdims=True) * 1000.0
        ref = np.zeros(d)
        ours = diffmorl.metrics.hypervolume(pts, ref)
        theirs = HV(ref_point=-ref)(-pts)
        t_ours = best_of(lambda: diffmorl.metrics.hypervolume(pts, ref), repeats)
        t_pymoo = best_of(lambda: HV(ref_point=-ref)(-pts), repeats)
        rows.append({"objectives": d, "points": n, "diffmorl_s": t_ours, "pymoo_s": t_pymoo,
                     "relative_difference": abs(ours - theirs) / theirs})
    return rows


def main():
    out = sys.argv[1] if len(sys.argv) > 1 else None
    steps, repeats = 200, 3
    result = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} CPUs",
              "python": platform.python_version(), "steps": steps, "env": [], "hv": []}
    print(f"| envs ({steps} steps, best of {repeats}) | diffmorl VectorEnv (MO-HalfCheetah-v2) | MOSyncVectorEnv (mo-halfcheetah-v5) | AsyncVectorEnv (a process per env) | diffmorl / sync |")
    print("|---|---|---|---|---|")
    for n in [1, 16, 101, 501]:
        ours = bench_diffmorl_env(n, steps, repeats)
        sync = bench_mo_gymnasium(n, steps, repeats, "sync")
        asy = bench_mo_gymnasium(n, steps, repeats, "async") if n <= 101 else None
        rate = lambda t: n * steps / t[0]
        row = {"n": n, "diffmorl_steps_per_s": rate(ours), "sync_steps_per_s": rate(sync),
               "async_steps_per_s": None if asy is None else rate(asy)}
        result["env"].append(row)
        print(f"| {n} | {rate(ours):,.0f} | {rate(sync):,.0f} | "
              f"{'–' if asy is None else f'{rate(asy):,.0f}'} | {rate(ours) / rate(sync):.1f}× |")
    print()
    print("| HV (best of 20) | diffmorl | pymoo | pymoo / diffmorl | relative difference |")
    print("|---|---|---|---|---|")
    for r in bench_hv(20):
        result["hv"].append(r)
        print(f"| {r['points']} points, {r['objectives']} objectives | {r['diffmorl_s'][0] * 1e3:.3f} ms | "
              f"{r['pymoo_s'][0] * 1e3:.3f} ms | {r['pymoo_s'][0] / r['diffmorl_s'][0]:.1f}× | {r['relative_difference']:.1e} |")
    if out:
        with open(out, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
