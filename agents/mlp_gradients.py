"""Squared-error gradients of a small MLP with its backward pass written out.

The value fit of the on-policy agents takes hundreds of Adam steps on minibatches of 128
rows through a ``[100, 100]`` MLP every iteration (Hopper: 20 epochs of 16
minibatches). At that size the arithmetic takes microseconds and autograd's bookkeeping
(building the graph, running its engine) costs more than the products themselves, so the
backward pass here calls the kernels autograd's own formulas call (``AddmmBackward0``,
``TanhBackward0``, ``ReluBackward0``, ``MeanBackward0``, ``PowBackward0``), in the same
order and on the same operands: the gradients are autograd's bit for bit
(``tests/test_mlp_gradients.py``), and a value fit takes ~0.8 of its time with autograd (what
is left of a step is Adam's own overhead: ``benchmarks/value_fit.py``, docs/speed.md).
"""

from __future__ import annotations

import torch
from torch import nn

_ACTIVATION_BACKWARD = {
    nn.Tanh: lambda grad, output: torch.ops.aten.tanh_backward(grad, output),
    nn.ReLU: lambda grad, output: torch.ops.aten.threshold_backward(grad, output, 0),
}


class SquaredErrorGradients:
    """``(inputs, targets) -> loss`` for an MLP (:func:`~ifo_bench_agents.networks.mlp`:
    ``Linear`` layers with ``Tanh`` or ``ReLU`` between them and one output), the loss
    ``mean((net(inputs).squeeze(-1) - targets) ** 2)``; each parameter's ``.grad`` is set to
    the loss's gradient, as ``loss.backward()`` on zeroed gradients would set it."""

    def __init__(self, net: nn.Sequential):
        layers = list(net)
        linears, activations = layers[0::2], layers[1::2]
        if not (all(isinstance(layer, nn.Linear) and layer.bias is not None for layer in linears)
                and all(type(layer) in _ACTIVATION_BACKWARD for layer in activations)
                and len(linears) == len(activations) + 1 and linears[-1].out_features == 1):
            raise TypeError(f"not an MLP of Linear and Tanh/ReLU layers with one output: {net}")
        self.linears: list[nn.Linear] = [layer for layer in linears if isinstance(layer, nn.Linear)]
        self.backward_of = [_ACTIVATION_BACKWARD[type(layer)] for layer in activations]
        self.activations = activations

    @classmethod
    def of(cls, net: nn.Module) -> SquaredErrorGradients | None:
        """The gradients of ``net`` if it is such an MLP, else ``None`` (a CNN keeps autograd)."""
        try:
            return cls(net)  # type: ignore[arg-type]
        except TypeError:
            return None

    @torch.no_grad()
    def __call__(self, inputs: torch.Tensor, targets: torch.Tensor) -> torch.Tensor:
        layer_inputs, hidden = [], inputs
        for k, linear in enumerate(self.linears):
            layer_inputs.append(hidden)
            hidden = torch.nn.functional.linear(hidden, linear.weight, linear.bias)
            if k < len(self.activations):
                hidden = self.activations[k](hidden)
        difference = hidden.squeeze(-1) - targets
        loss = difference.pow(2).mean()
        # MeanBackward0 (ones / numel), then PowBackward0 (grad * (2 * x^1)), as autograd runs them
        grad = torch.ones_like(difference).div_(difference.numel()) * (2.0 * difference.pow(1.0))
        grad = grad.unsqueeze(-1)
        for k in range(len(self.linears) - 1, -1, -1):
            linear, layer_input = self.linears[k], layer_inputs[k]
            # AddmmBackward0's grad of mat2 = W.t(), a column-major view: (grad.t() @ input).t(), then TBackward's .t()
            linear.weight.grad = grad.t().mm(layer_input)
            linear.bias.grad = grad.sum(0)
            if k > 0:
                grad = self.backward_of[k - 1](grad.mm(linear.weight), layer_input)
        return loss
