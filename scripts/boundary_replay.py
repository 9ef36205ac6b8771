"""A short replay of every reference agent and baseline (2,000 env steps, short settings, 2 eval episodes) on the
double pendulum or Hopper, printing its mean return in full: run it with two checkouts' code and compare (the process
boundary left every score bit for bit). One run per process, as ``ifo-bench evaluate`` runs them (a second run in
a process would inherit the first's torch settings in code from before the boundary):

    for a in gaifo gail tcn bco bco-alpha ifo_bench_agents.reinforcement:EnvRewardRL random expert; do
      for t in InvertedDoublePendulum Hopper; do
        (cd TREE && PYTHONPATH=TREE python /path/to/scripts/boundary_replay.py $a IfO/$t-v0); done; done
"""
import sys

import ifo_bench
import ifo_bench_agents
from ifo_bench import protocol
from ifo_bench.evaluate import run_one
from ifo_bench.protocol import PROTOCOLS
from ifo_bench_agents import config as config_module

print(ifo_bench.__file__, ifo_bench_agents.__file__)  # the checkout whose code runs
protocol.STEP_BUDGETS["InvertedDoublePendulum"] = 2000
protocol.STEP_BUDGETS["Hopper"] = 2048
q = PROTOCOLS["quick"]
PROTOCOLS["quick"] = q.__class__("quick", q.env_ids, (10,), (0,), eval_episodes=2)
config_module._OVERRIDES = {"rl": {"steps_per_iteration": 1000, "n_envs": 2, "value_epochs": 1},
                            "bco": {"pre_demo_steps": 1000, "inverse_epochs": 2, "policy_epochs": 2,
                                    "inverse_refit_epochs": 1, "policy_refit_epochs": 1, "alpha": 0.5, "rounds": 2},
                            "tcn": {"training_steps": 50}}
agent, env = sys.argv[1:3]
row = run_one(agent, "quick", env, 10, 0)
print(agent, env, row["status"], repr(row["mean_return"]), row["env_steps"], row["error"][:80], flush=True)
