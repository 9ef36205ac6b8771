"""Supervised regression with standardized inputs and targets: BCO's inverse-dynamics model
and its behavioural-cloning policy are both one of these."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from ifo_bench_agents.networks import Standardize, network_for
from ifo_bench_agents.vision import as_network_input, as_shape, is_pixels


class Regressor(nn.Module):
    """``x -> y`` by an MLP on standardized ``x`` (statistics fixed at the first fit), or by
    the paper's policy CNN on frames (``in_shape`` a frame stack; frames are only scaled)."""

    def __init__(self, in_shape: Sequence[int] | int, out_dim: int, hidden: Sequence[int], activation: str):
        super().__init__()
        shape = as_shape(in_shape)
        self.net = network_for(shape, out_dim, hidden, activation)
        self.x_norm = nn.Identity() if is_pixels(shape) else Standardize(shape[0])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net(self.x_norm(x))

    def set_input_statistics(self, x: np.ndarray) -> None:
        if isinstance(self.x_norm, Standardize):
            self.x_norm.fit(x)

    def fit(self, x: np.ndarray, y: np.ndarray, epochs: int, batch_size: int, learning_rate: float,
            generator: torch.Generator) -> float:
        """Adam on the mean squared error; returns the last epoch's mean loss."""
        x_t, y_t = as_network_input(x), torch.as_tensor(y, dtype=torch.float32)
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
        if x.dtype != np.uint8:
            return self(as_network_input(x)).numpy()
        # frames in chunks: a whole batch of CNN activations would not fit in memory
        return torch.cat([self(as_network_input(x[i: i + 4096])) for i in range(0, len(x), 4096)]).numpy()


class ClippedOutput(nn.Module):
    """A regressor whose output is clipped to the action bounds [-1, 1]."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.clamp(self.model(x), -1.0, 1.0)
