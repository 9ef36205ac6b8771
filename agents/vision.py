"""The paper's networks for pixel observations (its Figure 2), and the one place that tells
pixel inputs from low-dim ones.

- :class:`PolicyCNN`: the policy's trunk on the 4-frame 64x64 grayscale stack: an 8x8
  convolution with stride 4 and 8 filters, a 4x4 convolution with stride 2 and 16 filters,
  a 128-unit fully connected layer, ReLU after each. The value function, TCN's embedding and
  BCO's models use the same trunk.
- :class:`TransitionCNN`: the discriminator on the 3 frames from t-1 to t+1: three 5x5
  convolutions with stride 2 and 16, 32 and 64 filters, leaky ReLU after each, then one
  linear output.

Frames stay ``uint8`` until a network's first layer, which scales them to [0, 1].
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

#: Output width of the policy trunk's fully connected layer (the paper's 128).
TRUNK_FEATURES = 128


def as_shape(shape: int | Sequence[int]) -> tuple[int, ...]:
    """An observation size (an int, as the low-dim agents give it) or shape, as a shape."""
    return (shape,) if isinstance(shape, int) else tuple(shape)


def is_pixels(obs_shape: Sequence[int]) -> bool:
    """Whether an observation of this shape is a frame stack ``(frames, height, width)``."""
    return len(obs_shape) == 3


def as_network_input(x: np.ndarray) -> torch.Tensor:
    """An array as a network's input: frames stay ``uint8`` (a quarter of float32's memory;
    the network scales them), anything else becomes float32."""
    return torch.as_tensor(x) if x.dtype == np.uint8 else torch.as_tensor(x, dtype=torch.float32)


def scaled(x: torch.Tensor) -> torch.Tensor:
    """``uint8`` frames -> float in [0, 1], a batch of stacks laid out channels-last (see
    :data:`LAYOUT`); anything else as it is (taken as already scaled)."""
    if x.dtype != torch.uint8:
        return x
    layout = LAYOUT if x.dim() == 4 else torch.preserve_format
    # in place on the fresh float copy: one full-size allocation instead of two (half the time)
    return x.to(torch.float32, memory_format=layout).div_(255.0)


#: The memory layout of the CNNs' weights and inputs: on a CPU, oneDNN's convolutions run
#: faster channels-last (measured on one core: the policy trunk's weight gradient 2.3x, a
#: value-fit step 1.8x, the discriminator's forward and backward 1.4x); the networks'
#: outputs are the same up to rounding.
LAYOUT = torch.channels_last


class _Scale(nn.Module):
    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return scaled(x).contiguous(memory_format=LAYOUT)  # no copy when it already is


def _flat_size(layers: nn.Module, in_shape: Sequence[int]) -> int:
    with torch.no_grad():
        return int(layers(torch.zeros(1, *in_shape)).shape[1])


class PolicyCNN(nn.Module):
    """The paper's policy trunk: ``(N, frames, 64, 64)`` -> ``(N, 128)`` features."""

    def __init__(self, in_shape: Sequence[int]):
        super().__init__()
        convs = nn.Sequential(
            _Scale(),
            nn.Conv2d(in_shape[0], 8, kernel_size=8, stride=4), nn.ReLU(),
            nn.Conv2d(8, 16, kernel_size=4, stride=2), nn.ReLU(),
            nn.Flatten(),
        )
        self.layers = nn.Sequential(*convs, nn.Linear(_flat_size(convs, in_shape), TRUNK_FEATURES), nn.ReLU())
        self.to(memory_format=LAYOUT)  # type: ignore[call-overload]  # Module.to takes it; torch's stubs omit it

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)


class TransitionCNN(nn.Module):
    """The paper's discriminator on ``(N, 3, 64, 64)`` frames t-1, t, t+1 -> ``(N, 1)`` logits."""

    def __init__(self, in_shape: Sequence[int]):
        super().__init__()
        convs = nn.Sequential(
            _Scale(),
            nn.Conv2d(in_shape[0], 16, kernel_size=5, stride=2), nn.LeakyReLU(0.2),
            nn.Conv2d(16, 32, kernel_size=5, stride=2), nn.LeakyReLU(0.2),
            nn.Conv2d(32, 64, kernel_size=5, stride=2), nn.LeakyReLU(0.2),
            nn.Flatten(),
        )
        self.layers = nn.Sequential(*convs, nn.Linear(_flat_size(convs, in_shape), 1))
        self.to(memory_format=LAYOUT)  # type: ignore[call-overload]  # Module.to takes it; torch's stubs omit it

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.layers(x)
