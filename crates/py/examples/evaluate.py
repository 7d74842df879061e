"""Evaluates a trained diffmorl agent over 101 preferences in a batched environment and
prints HV and EUM beside the behaviour data's HV (README, "From Python"; docs/guide/python.md).

    python crates/py/examples/evaluate.py DATA.pkl RUN_DIR
"""
import sys, numpy as np, diffmorl
from diffmorl import metrics
data = diffmorl.load_dataset(sys.argv[1])                        # a D4MORL .pkl (or .safetensors)
agent = diffmorl.load_agent(sys.argv[2])                         # any run of `diffmorl train`
prefs = diffmorl.preference_grid(agent.n_objectives, 101)
env = diffmorl.envs.make(agent.env_id, num_envs=101, autoreset_mode="disabled")
obs, _ = env.reset(seed=0); agent.reset(prefs, seed=0); done = np.zeros(101, dtype=bool)
while not done.all():                                            # one episode per preference
    live = np.flatnonzero(~done); actions = np.zeros((101, agent.act_dim))
    actions[live] = agent.act(obs[live], active=live)
    obs, reward, term, trunc, _ = env.step(actions); agent.observe(reward[live], active=live); done |= term | trunc
ref = env.hv_reference
print(f"behaviour HV {metrics.hypervolume(data.returns(), ref):.6g}  agent HV {metrics.hypervolume(env.returns, ref):.6g}  "
      f"EUM {metrics.expected_utility(env.returns, prefs):.6g}  (HV reference {ref.tolist()})")
