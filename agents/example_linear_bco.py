"""A complete, minimal ifo-bench agent: linear behavioural cloning from observation.

It shows everything an agent does, in one file and ~40 lines:

1. explore with random actions, within the env-step budget (``context.make_env``),
2. fit a linear inverse-dynamics model ``a ≈ W [s, s', 1]`` by least squares,
3. label the state-only demos with inferred actions,
4. fit a linear policy ``a ≈ V [s, 1]`` and return it.

Run it with:  ifo-bench evaluate agents/example_linear_bco.py --tasks InvertedDoublePendulum
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ifo_bench.agent import TrainContext
    from ifo_bench.rollout import Policy


class LinearBCO:
    name = "example-linear-bco"
    version = "1.0"

    def __init__(self, exploration_steps: int = 20_000, ridge: float = 1e-3):
        self.exploration_steps = exploration_steps
        self.ridge = ridge

    def _fit(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        x = np.hstack([x, np.ones((len(x), 1))])
        return np.linalg.solve(x.T @ x + self.ridge * np.eye(x.shape[1]), x.T @ y)

    def train(self, context: TrainContext) -> Policy:
        env = context.make_env()
        rng = np.random.default_rng(context.seed)
        states, next_states, actions = [], [], []
        obs, _ = env.reset(seed=context.seed)
        for _ in range(min(self.exploration_steps, context.steps_left)):
            action = rng.uniform(-1, 1, env.action_space.shape).astype(np.float32)
            next_obs, _, terminated, truncated, _ = env.step(action)
            states.append(obs)
            next_states.append(next_obs)
            actions.append(action)
            obs = env.reset()[0] if terminated or truncated else next_obs
        inverse = self._fit(np.hstack([states, next_states]), np.array(actions))
        demo_s = np.concatenate([d.observations[:-1] for d in context.demos])
        demo_next = np.concatenate([d.observations[1:] for d in context.demos])
        inferred = np.hstack([demo_s, demo_next, np.ones((len(demo_s), 1))]) @ inverse
        policy = self._fit(demo_s, np.clip(inferred, -1, 1))
        context.logger.info("explored %d steps, cloned %d demo transitions", len(states), len(demo_s))
        return lambda s: np.clip(np.append(s, 1.0) @ policy, -1, 1).astype(np.float32)
