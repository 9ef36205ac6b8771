"""Supervised regression with standardized inputs and targets: BCO's inverse-dynamics model
and its behavioural-cloning policy are both one of these."""

from __future__ import annotations

from typing import Sequence

import numpy as np
import torch
from torch import nn

from ifo_bench_agents.networks import Standardize, mlp


class Regressor(nn.Module):
    """``x -> y`` by an MLP on standardized ``x`` (statistics fixed at the first fit)."""

    def __init__(self, in_dim: int, out_dim: int, hidden: Sequence[int], activation: str):
        super().__init__()
        self.net = mlp(in_dim, out_dim, hidden, activation)
        self.x_norm = Standardize(in_dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.x_norm(x))

    def set_input_statistics(self, x: np.ndarray) -> None:
        self.x_norm.fit(x)

    def fit(self, x: np.ndarray, y: np.ndarray, epochs: int, batch_size: int, learning_rate: float,
            generator: torch.Generator) -> float:
        """Adam on the mean squared error; returns the last epoch's mean loss."""
        x_t, y_t = torch.as_tensor(x, dtype=torch.float32), torch.as_tensor(y, dtype=torch.float32)
        optimizer = torch.optim.Adam(self.net.parameters(), lr=learning_rate)
        epoch_loss = float("nan")
        for _ in range(epochs):
            order, losses = torch.randperm(len(x_t), generator=generator), []
            for start in range(0, len(x_t), batch_size):
                idx = order[start: start + batch_size]
                loss = ((self(x_t[idx]) - y_t[idx]) ** 2).mean()
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                losses.append(float(loss.detach()))
            epoch_loss = float(np.mean(losses))
        return epoch_loss

    @torch.no_grad()
    def predict(self, x: np.ndarray) -> np.ndarray:
        return self(torch.as_tensor(x, dtype=torch.float32)).numpy()


class ClippedOutput(nn.Module):
    """A regressor whose output is clipped to the action bounds [-1, 1]."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.clamp(self.model(x), -1.0, 1.0)
