"""The evaluation protocols, fixed in code: tasks, demo counts, seeds, budgets, evaluation.

=========  ==========================================================================
``quick``  the four low-dim tasks, 10 demos, seeds 0-2; fits one agent's sweep in about
           two hours on a 2-core machine (with 2 workers)
``full``   the paper's: all eight tasks, 1/5/10/25 demos, ten trials (seeds 0-9); for a
           cluster
``long``   a diagnostic, not a leaderboard protocol: quick's Hopper and Walker2D runs with
           three times the env-step budget (3M), to measure how far the walkers' scores
           are held back by the budget; ``ifo-bench submit`` refuses its rows
``pixels`` quick's runs on the four pixel tasks (10 demos, seeds 0-2), with the pixel
           budgets (twice the low-dim ones); the leaderboard's pixel tables
``tune``   not a leaderboard protocol either: the four low-dim tasks at 10 demos with the
           tuning seeds 100-104, which no other protocol uses; hyperparameters are chosen
           on these runs (``scripts/tune.py``), never on protocol seeds
``tune-pixels`` the same on the four pixel tasks, with the pixel budgets
           (``scripts/tune.py --obs pixels``)
=========  ==========================================================================

Both evaluate the returned policy on ``eval_episodes`` episodes per run, calling it on each
observation as returned (agents return their deterministic policy, e.g. the mean action),
with reset seeds ``1_000_000 + 1000 * seed + i``: disjoint from the demo seeds
(10,000-10,049), the reference seeds (20,000-30,099) and between runs. A run's demos are
the first ``n_demos`` frozen demonstrations of its task, the same for every seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace

from ifo_bench.envs.registration import TASKS, get_env_id, obs_type_of, task_of

EVAL_SEED_BASE = 1_000_000

#: Environment steps an agent may take per run, by task (pixel tasks get twice as many).
STEP_BUDGETS = {
    "InvertedPendulumSwingup": 500_000,
    "InvertedDoublePendulum": 300_000,
    "Hopper": 1_000_000,
    "Walker2D": 1_000_000,
}


@dataclass(frozen=True)
class EvaluationProtocol:
    name: str
    env_ids: tuple[str, ...]
    demo_counts: tuple[int, ...]
    seeds: tuple[int, ...]
    eval_episodes: int = 10
    pixel_budget_factor: int = 2
    budget_factor: int = 1  # over STEP_BUDGETS
    on_leaderboard: bool = True  # False: a diagnostic whose rows submit refuses

    def budget(self, env_id: str) -> int:
        factor = self.pixel_budget_factor if obs_type_of(env_id) == "pixels" else 1
        return STEP_BUDGETS[task_of(env_id)] * factor * self.budget_factor

    def time_limit_s(self, env_id: str) -> float:
        """A run's wall-clock limit: generous (10 minutes plus one second per 100 budgeted
        env steps: 2.9 hours for 1M steps, about 20x what the reference agents need on one
        core), so that only a hung or runaway run meets it; ``ifo-bench evaluate
        --time-limit`` overrides it."""
        return 600.0 + self.budget(env_id) / 100

    def eval_seeds(self, seed: int) -> list[int]:
        return [EVAL_SEED_BASE + 1000 * seed + i for i in range(self.eval_episodes)]

    def runs(self, env_ids: Sequence[str] | None = None, demo_counts: Sequence[int] | None = None,
             seeds: Sequence[int] | None = None) -> list[tuple[str, int, int]]:
        """``(env_id, n_demos, seed)`` of every run, optionally restricted to some of the
        protocol's tasks, demo counts and seeds (anything else is a ``ValueError``)."""
        for what, chosen, allowed in (("task", env_ids, self.env_ids), ("demo count", demo_counts, self.demo_counts),
                                      ("seed", seeds, self.seeds)):
            outside = [c for c in chosen or () if c not in allowed]
            if outside:
                raise ValueError(
                    f"{what} {', '.join(map(str, outside))} is not part of the {self.name} protocol; "
                    f"its {what}s are: {', '.join(map(str, allowed))}"
                )
        return [
            (e, n, s)
            for e in (env_ids or self.env_ids)
            for n in (demo_counts or self.demo_counts)
            for s in (seeds or self.seeds)
        ]


LOW_DIM = tuple(get_env_id(t) for t in TASKS)
PIXELS = tuple(get_env_id(t, "pixels") for t in TASKS)
#: Seeds for choosing hyperparameters; no leaderboard protocol uses them.
TUNING_SEEDS = (100, 101, 102, 103, 104)
QUICK = EvaluationProtocol("quick", env_ids=LOW_DIM, demo_counts=(10,), seeds=(0, 1, 2))
PROTOCOLS = {
    "quick": QUICK,
    "full": EvaluationProtocol(
        "full",
        env_ids=LOW_DIM + PIXELS,
        demo_counts=(1, 5, 10, 25),
        seeds=tuple(range(10)),
    ),
    # quick's walker runs, derived from it so that demos, seeds and evaluation stay the same
    "long": replace(QUICK, name="long", env_ids=(get_env_id("Hopper"), get_env_id("Walker2D")), budget_factor=3,
                    on_leaderboard=False),
    "tune": replace(QUICK, name="tune", seeds=TUNING_SEEDS, on_leaderboard=False),
    # the tuning seeds on the pixel tasks, with the pixel budgets (pixel settings are chosen here)
    "tune-pixels": replace(QUICK, name="tune-pixels", env_ids=PIXELS, seeds=TUNING_SEEDS, on_leaderboard=False),
    # the same with three times the budget: where a curve still climbs at the budget's end, how far it goes
    # (a pixel budget is chosen here, from curves)
    "tune-pixels-long": replace(QUICK, name="tune-pixels-long", env_ids=PIXELS, seeds=TUNING_SEEDS, budget_factor=3,
                                on_leaderboard=False),
    # the pixel tasks as quick has the low-dim ones: 10 demos, seeds 0-2, the pixel budgets
    "pixels": replace(QUICK, name="pixels", env_ids=PIXELS),
}


def get_protocol(name: str) -> EvaluationProtocol:
    """The protocol of that name; an unknown one is a ``ValueError`` listing them."""
    if name not in PROTOCOLS:
        raise ValueError(f"unknown protocol {name!r}; the protocols are: {', '.join(PROTOCOLS)}")
    return PROTOCOLS[name]
