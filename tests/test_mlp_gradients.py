"""The value fit's written-out backward pass gives autograd's gradients bit for bit."""

from __future__ import annotations

import copy

import pytest
import torch

from ifo_bench_agents.mlp_gradients import SquaredErrorGradients
from ifo_bench_agents.networks import mlp
from ifo_bench_agents.vision import TRUNK_FEATURES, PolicyCNN


def _fit(net: torch.nn.Sequential, inputs, targets, batch: int, written_out: bool) -> torch.nn.Sequential:
    """Adam steps over minibatches of ``batch`` rows, as the value fit takes them."""
    optimizer = torch.optim.Adam(net.parameters(), lr=1e-3, foreach=True)
    gradients = SquaredErrorGradients(net) if written_out else None
    generator = torch.Generator().manual_seed(1)
    for _ in range(3):
        order = torch.randperm(len(inputs), generator=generator)
        for start in range(0, len(inputs), batch):
            idx = order[start: start + batch]
            optimizer.zero_grad()
            if gradients is not None:
                gradients(inputs[idx], targets[idx])
            else:
                ((net(inputs[idx]).squeeze(-1) - targets[idx]) ** 2).mean().backward()
            optimizer.step()
    return net


@pytest.mark.parametrize("activation", ["tanh", "relu"])
@pytest.mark.parametrize("hidden, batch", [([100, 100], 128), ([64], 100), ([32, 16, 8], 37)])
def test_written_out_backward_equals_autograd_bit_for_bit(activation, hidden, batch):
    torch.manual_seed(0)
    net = mlp(11, 1, hidden, activation)
    inputs, targets = torch.randn(1000, 11), torch.randn(1000) * 30
    by_autograd = _fit(copy.deepcopy(net), inputs, targets, batch, written_out=False)
    written_out = _fit(copy.deepcopy(net), inputs, targets, batch, written_out=True)
    for a, b in zip(by_autograd.parameters(), written_out.parameters(), strict=True):
        assert torch.equal(a, b)
    assert not torch.equal(net[0].weight, written_out[0].weight)  # it did train


def test_loss_is_the_mean_squared_error_and_one_step_grads_match():
    torch.manual_seed(3)
    net = mlp(5, 1, [8, 8], "tanh")
    inputs, targets = torch.randn(20, 5), torch.randn(20)
    loss = SquaredErrorGradients(net)(inputs, targets)
    written = [p.grad.clone() for p in net.parameters()]
    net.zero_grad()
    expected = ((net(inputs).squeeze(-1) - targets) ** 2).mean()
    expected.backward()
    assert torch.equal(loss, expected.detach())
    for grad, p in zip(written, net.parameters(), strict=True):
        assert torch.equal(grad, p.grad)


def test_other_networks_are_refused():
    cnn = torch.nn.Sequential(PolicyCNN((4, 64, 64)), torch.nn.Linear(TRUNK_FEATURES, 1))
    assert SquaredErrorGradients.of(cnn) is None
    assert SquaredErrorGradients.of(mlp(5, 2, [8], "tanh")) is None  # two outputs
    assert SquaredErrorGradients.of(torch.nn.Sequential(torch.nn.Linear(5, 8), torch.nn.Sigmoid(),
                                                        torch.nn.Linear(8, 1))) is None
    assert SquaredErrorGradients.of(mlp(5, 1, [8], "relu")) is not None
    with pytest.raises(TypeError, match="not an MLP"):
        SquaredErrorGradients(torch.nn.Sequential(torch.nn.Linear(5, 1), torch.nn.Tanh()))
