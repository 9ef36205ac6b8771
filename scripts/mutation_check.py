"""Planted-bug (mutation) check: does the default test suite catch the bugs that would corrupt results?

Each mutant below is one realistic bug in a module where a silent error would change scores:
the envs, the demos, the references, aggregation, the protocol runner, and the reference
agents' core (policy optimization, the discriminator, BCO). For each, the script copies the
checked-out tree (tracked files) into a temporary folder, plants the bug, runs the README's
test command there (``python -m pytest -x -q``, which stops at the first failing test) and
records whether the suite caught it. To be quick, each mutant first meets the test files
of its module (:data:`RELEVANT_TESTS`); only a mutant that survives them meets the whole
default suite, so "caught" always means "caught by the default suite". Not part of the
default test run: about 15-30 minutes on an idle machine::

    python scripts/mutation_check.py              # all mutants; prints the table and the score
    python scripts/mutation_check.py --only 3 7   # some of them (numbers as in the table)
    python scripts/mutation_check.py --list

A mutant whose snippet no longer occurs in the file is reported as "stale" (the code moved):
update its snippet rather than dropping it.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Mutant:
    path: str
    original: str
    mutated: str
    bug: str


#: The test files that exercise each module (a first, quick pass; survivors meet the whole suite).
RELEVANT_TESTS = {
    "ifo_bench/envs/": ["tests/test_envs.py", "tests/test_differential.py", "tests/test_hostile.py"],
    "ifo_bench/demos.py": ["tests/test_demos.py"],
    "ifo_bench/references.py": ["tests/test_experts_and_scores.py", "tests/test_leaderboard.py"],
    "ifo_bench/scoring.py": ["tests/test_experts_and_scores.py", "tests/test_leaderboard.py"],
    "ifo_bench/aggregate.py": ["tests/test_leaderboard.py"],
    "ifo_bench/evaluate.py": ["tests/test_evaluate.py", "tests/test_hostile.py"],
    "ifo_bench/processes.py": ["tests/test_processes.py", "tests/test_hostile.py"],
    "agents/off_policy.py": ["tests/test_off_policy.py", "tests/test_method_definitions.py"],
    "agents/policy_optimization.py": ["tests/test_iterates.py", "tests/test_method_definitions.py",
                                      "tests/test_agents.py"],
    "agents/": ["tests/test_method_definitions.py", "tests/test_agents.py"],
}

MUTANTS = [
    # --- envs
    Mutant(
        "ifo_bench/envs/locomotion.py",
        "electricity_cost: ClassVar[float] = -2.0",
        "electricity_cost: ClassVar[float] = -0.2",
        "walkers: electricity cost 10x too small",
    ),
    Mutant(
        "ifo_bench/envs/locomotion.py",
        "alive = 1.0 if height > 0.8 and abs(self._pitch) < 1.0 else -1.0",
        "alive = 1.0 if height > 0.6 and abs(self._pitch) < 1.0 else -1.0",
        "walkers: fall height threshold",
    ),
    Mutant(
        "ifo_bench/envs/locomotion.py",
        "return np.clip(np.concatenate([more, joints, self._feet_contact]), -5, +5)",
        "return np.clip(np.concatenate([more, joints, self._feet_contact]), -50, +50)",
        "walkers: observation clip",
    ),
    Mutant(
        "ifo_bench/envs/pendulum.py",
        "upright = math.cos(self._theta)",
        "upright = math.sin(self._theta)",
        "swing-up: reward sin instead of cos",
    ),
    Mutant(
        "ifo_bench/envs/bullet_env.py",
        "self._frames = np.concatenate([self._frames[1:], frame[None]])",
        "self._frames = np.concatenate([frame[None], self._frames[:-1]])",
        "pixels: newest frame first",
    ),
    Mutant(
        "ifo_bench/envs/camera.py",
        "cameraTargetPosition=(x, y, z),",
        "cameraTargetPosition=(x, y, z + 0.1),",
        "pixels: camera moved by 10 cm",
    ),
    Mutant(
        "ifo_bench/envs/camera.py",
        "return ((weighted + 500) // 1000).astype(np.uint8)",
        "return (weighted // 1000).astype(np.uint8)",
        "pixels: grayscale rounding",
    ),
    # --- demos and references
    Mutant(
        "ifo_bench/demos.py",
        "    if actual != expected:\n        raise DemoIntegrityError(",
        "    if False:\n        raise DemoIntegrityError(",
        "demos: sha256 never checked",
    ),
    Mutant("ifo_bench/demos.py", "        if e >= n_demos:", "        if e >= n_demos - 1:", "demos: one demo too few"),
    Mutant(
        "ifo_bench/scoring.py",
        "scores = (values - random) / (expert - random)",
        "scores = (values - random) / (expert - random + 1.0)",
        "score: wrong denominator",
    ),
    # --- aggregation
    Mutant(
        "ifo_bench/aggregate.py",
        "    cut = int(0.25 * len(values))",
        "    cut = int(0.2 * len(values))",
        "IQM: trims 20% instead of 25%",
    ),
    Mutant(
        "ifo_bench/aggregate.py",
        "    indices = stratified_resamples(rng, [len(s) for s in tasks], reps)\n"
        "    starts = np.cumsum([0] + [len(s) for s in tasks])\n"
        "    return [s[indices[:, a:b]] for s, a, b in zip(tasks, starts[:-1], starts[1:], strict=True)]\n",
        "    pooled = np.concatenate(tasks)\n"
        "    indices = rng.integers(0, len(pooled), (reps, len(pooled)))\n"
        "    starts = np.cumsum([0] + [len(s) for s in tasks])\n"
        "    return [pooled[indices[:, a:b]] for a, b in zip(starts[:-1], starts[1:], strict=True)]\n",
        "bootstrap: pools all runs instead of resampling within tasks",
    ),
    Mutant(
        "ifo_bench/aggregate.py",
        'grouped.agg(mean="mean", std="std", seeds="count")',
        'grouped.agg(mean="median", std="std", seeds="count")',
        "per-task: median instead of mean",
    ),
    # --- the protocol runner
    Mutant(
        "ifo_bench/evaluate.py",
        "returns = policy_returns(env_id, agent_process.act, protocol.eval_seeds(seed))",
        "returns = policy_returns(env_id, agent_process.act, protocol.eval_seeds(0))",
        "evaluation: every run on seed 0's episodes",
    ),
    Mutant("ifo_bench/evaluate.py", "(set() if retry_failed else failed)", "(failed if retry_failed else set())",
           "--retry-failed inverted"),
    Mutant(
        "ifo_bench/evaluate.py",
        "if unaccounted > 0:",
        "if unaccounted > 1000:",
        "budget: 1,000 free steps outside the budget",
    ),
    # --- policy optimization
    Mutant(
        "agents/policy_optimization.py",
        "deltas = rewards + gamma * next_values * (1.0 - terminated) - values",
        "deltas = rewards + gamma * next_values - values",
        "GAE bootstraps through terminations",
    ),
    Mutant(
        "agents/policy_optimization.py",
        "running = deltas[t] + gamma * lam * (1.0 - done[t]) * running",
        "running = deltas[t] + gamma * lam * running",
        "GAE leaks across episode ends",
    ),
    Mutant(
        "agents/policy_optimization.py",
        "if divergence <= 1.5 * max_kl and improvement > 0:",
        "if improvement > 0:",
        "TRPO line search ignores the KL limit",
    ),
    Mutant(
        "agents/policy_optimization.py",
        "            self.returns[episode_ends[t]] = 0.0\n",
        "",
        "reward scaler: discounted return never reset",
    ),
    Mutant(
        "agents/policy_optimization.py",
        "        adv = (adv - adv.mean()) / (adv.std() + 1e-8)",
        "        adv = (adv.mean() - adv) / (adv.std() + 1e-8)",
        "advantages negated",
    ),
    # --- the discriminator
    Mutant(
        "agents/adversarial.py",
        "return F.softplus(-logits)  # -log sigmoid(logit)",
        "return -F.softplus(-logits)  # -log sigmoid(logit)",
        "policy reward log D instead of -log D",
    ),
    Mutant(
        "agents/adversarial.py",
        "F.binary_cross_entropy_with_logits(expert_logits, torch.zeros_like(expert_logits))",
        "F.binary_cross_entropy_with_logits(expert_logits, torch.ones_like(expert_logits))",
        "D: expert labelled as imitator",
    ),
    Mutant(
        "agents/adversarial.py",
        "self.model.norm.update(torch.cat([expert, imitator]).numpy())",
        "self.model.norm.update(expert.numpy())",
        "D normalization from expert data only",
    ),
    Mutant(
        "agents/adversarial.py",
        "if (self.iterations - 1) % self.config.update_every:",
        "if self.iterations % self.config.update_every:",
        "D update schedule off by one",
    ),
    # --- BCO
    Mutant(
        "agents/bco.py",
        "return np.clip(inverse.predict(transition_inputs(states, next_states)), -1.0, 1.0)",
        "return np.clip(inverse.predict(transition_inputs(next_states, states)), -1.0, 1.0)",
        "BCO infers actions from (s', s)",
    ),
    Mutant(
        "agents/bco.py",
        "policy_loss = policy.fit(demo_s, inferred, epochs",
        "policy_loss = policy.fit(demo_next, inferred, epochs",
        "BCO clones on s' instead of s",
    ),
    # --- what each method's learned parts are fed (tests/test_method_definitions.py)
    Mutant(
        'agents/adversarial.py',
        'transition_features(d.observations[:-1], d.observations[1:]) for d in context.demos',
        'transition_features(d.observations[1:], d.observations[:-1]) for d in context.demos',
        "GAIfO: the demos' transitions reversed in time (built unlike the imitator's)",
    ),
    Mutant(
        'agents/adversarial.py',
        'return transition_features(batch.flat("obs"), batch.flat("next_obs"))',
        'return transition_features(batch.flat("obs"), batch.flat("obs"))',
        "GAIfO: the imitator's transition is (s, s)",
    ),
    Mutant(
        'agents/adversarial.py',
        'np.clip(batch.flat("actions"), -1.0, 1.0)',
        'batch.flat("actions")',
        "GAIL: the imitator's actions unclipped (the expert's are)",
    ),
    Mutant(
        'agents/bco.py',
        'inverse_loss = inverse.fit(x, actions,',
        'inverse_loss = inverse.fit(x, np.roll(actions, 1, axis=0),',
        "BCO: the inverse model learns each transition's previous action",
    ),
    Mutant(
        'agents/bco.py',
        '        experience.states.append(obs)\n',
        '        experience.states.append(next_obs)\n',
        "BCO: the agent's transitions recorded as (s', s')",
    ),
    Mutant(
        'agents/tcn.py',
        't_next = np.minimum(batch.flat("timesteps") + 1, len(self.targets) - 1)',
        't_next = np.minimum(batch.flat("timesteps"), len(self.targets) - 1)',
        "TCN: the reward's time alignment off by one",
    ),
    Mutant(
        'agents/tcn.py',
        'reached = self.embedding(torch.as_tensor(batch.flat("next_obs")))',
        'reached = self.embedding(torch.as_tensor(batch.flat("obs")))',
        'TCN: the reward embeds the state before the step',
    ),
    # --- DACfO (agents/off_policy.py) and its inverse-action regularizer
    Mutant(
        "agents/off_policy.py",
        'return -self.model.logits(torch.cat([sample["obs"], sample["next_obs"]], dim=-1))',
        'return self.model.logits(torch.cat([sample["obs"], sample["next_obs"]], dim=-1))',
        "DACfO: reward logit D instead of -logit D (pays for looking unlike the demos)",
    ),
    Mutant(
        "agents/off_policy.py",
        "    next_obs[terminal] = absorbing_state\n",
        "",
        "DACfO: a termination does not lead to the absorbing state",
    ),
    Mutant(
        "agents/off_policy.py",
        "targets = self.model.infer(states, next_states)",
        "targets = self.model.infer(states, states)",
        "DACfO's regularizer: I infers the demo's action from (s, s)",
    ),
    Mutant(
        "agents/off_policy.py",
        "actor_states = with_flag(states, 0.0) if self.model.absorbing else states",
        "actor_states = with_flag(next_states, 0.0) if self.model.absorbing else next_states",
        "DACfO's regularizer: the actor is pulled toward the inferred action at s' instead of s",
    ),
    # --- settings per variant and the walkers' late-collapse remedies (issue 29 D3)
    Mutant(
        "agents/config.py",
        "for name, options in (per_obs_type[obs_type] or {}).items():",
        'for name, options in (per_obs_type["state"] or {}).items():',
        "the low-dim [state.*] options built into the pixel variant (and its [pixels.*] into none)",
    ),
    Mutant(
        "agents/policy_optimization.py",
        "(config.max_kl_final - config.max_kl) * (steps_before_batch / budget)",
        "(config.max_kl_final - config.max_kl) * ((steps_before_batch + config.steps_per_iteration) / budget)",
        "TRPO's decaying trust region a batch ahead of the budget spent",
    ),
    # --- run processes (after the rest, so that the numbers above stay those of earlier reports)
    Mutant(
        "ifo_bench/processes.py",
        "on_exit(process.pid)  # a process killed or stopped",
        "pass  # a process killed or stopped",
        "run processes: a finished run's temporary folder never removed",
    ),
]


def copy_tree(destination: Path) -> None:
    """The tracked files of the checkout (with their working-tree content) into ``destination``;
    ``ifo_bench_agents`` points at ``agents/`` so that the copy's own code is imported."""
    files = subprocess.run(["git", "ls-files", "-z"], cwd=REPO, capture_output=True, check=True).stdout.split(b"\0")
    for name in filter(None, files):
        source = REPO / name.decode()
        if source.is_file():
            target = destination / name.decode()
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    (destination / "ifo_bench_agents").symlink_to("agents")


def relevant_tests(path: str) -> list[str]:
    return next(tests for prefix, tests in RELEVANT_TESTS.items() if path.startswith(prefix))


def run_suite(tree: Path, timeout: float, tests: list[str] | None = None) -> tuple[bool, str]:
    """``(passed, last line)`` of the default suite (or of ``tests`` in it, with the default
    options) in ``tree``, its own code first on the path."""
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    try:
        done = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *(tests or [])],
                              cwd=tree, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return False, f"timed out after {timeout:.0f} s"
    lines = [line for line in done.stdout.splitlines() if line.strip()]
    failed = [line for line in lines if line.startswith(("FAILED", "ERROR"))]
    return done.returncode == 0, (failed[0][:160] if failed else lines[-1] if lines else done.stderr.strip()[-200:])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", type=int, metavar="N", help="run these mutants (1-based)")
    parser.add_argument("--list", action="store_true", help="list the mutants and exit")
    parser.add_argument("--timeout", type=float, default=900, help="seconds per suite run")
    args = parser.parse_args()
    chosen = [(k, m) for k, m in enumerate(MUTANTS, 1) if not args.only or k in args.only]
    if args.list:
        for k, m in chosen:
            print(f"{k:2d}. {m.path}: {m.bug}")
        return 0
    with tempfile.TemporaryDirectory(prefix="ifo-mutants-") as scratch:
        clean = Path(scratch) / "clean"
        copy_tree(clean)
        ok, line = run_suite(clean, args.timeout)
        if not ok:
            print(f"the unmutated suite fails in the copy ({line}); fix that first")
            return 2
        print("| # | module | planted bug | caught | suite's last line | time (s) |\n|---|---|---|---|---|---:|")
        caught = stale = 0
        for k, mutant in chosen:
            tree = Path(scratch) / f"m{k}"
            shutil.copytree(clean, tree, symlinks=True)
            target = tree / mutant.path
            text = target.read_text()
            if text.count(mutant.original) != 1:
                print(
                    f"| {k} | {mutant.path} | {mutant.bug} | stale "
                    f"| snippet found {text.count(mutant.original)} times | |"
                )
                stale += 1
                continue
            target.write_text(text.replace(mutant.original, mutant.mutated))
            start = time.perf_counter()
            passed, line = run_suite(tree, args.timeout, relevant_tests(mutant.path))
            if passed:  # the module's own tests missed it: does anything in the suite catch it?
                passed, line = run_suite(tree, args.timeout)
            caught += not passed
            print(f"| {k} | {mutant.path} | {mutant.bug} | {'no' if passed else 'yes'} | {line} | "
                  f"{time.perf_counter() - start:.0f} |", flush=True)
            shutil.rmtree(tree)
    live = len(chosen) - stale
    print(f"\ncaught {caught} of {live} planted bugs ({100 * caught / max(live, 1):.0f}%)"
          + (f"; {stale} stale" if stale else ""))
    return 0 if caught == live else 1


if __name__ == "__main__":
    sys.exit(main())
