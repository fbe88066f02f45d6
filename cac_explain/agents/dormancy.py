"""ACE's gradient-dormancy reset: measure how many neurons the actor's gradient no longer reaches,
then blend every network with a fresh initialisation by a factor that measure sets.

Followed from the ACE code (GitHub jity16/ACE-Off-Policy-Actor-Critic-with-Causality-Aware-
Entropy-Regularization), read for this:

* `model/algorithm.py`, `ACE_agent.update_parameters`, its last block: at the update with index
  `updates` (counted from 0), when `updates % reset_interval == 0 and updates > 5000`, the
  policy's dormant share is measured (`cal_dormant_grad(self.policy, percentage=0.05)`), the
  factor is `perturb_factor(share)`, and with `reset == "reset"` (main_causal.py's default) the
  policy, the critic and the target critic are each `perturb`ed by it.
* `model/dormant_utils.py` `cal_dormant_grad`: for every `nn.Linear` of the network, the output
  layers included, a neuron (a row of the weight) is dormant when the norm of its weight
  gradient is under `percentage` times the mean row norm of its layer; the share is dormant
  neurons over all neurons of all layers.
* `perturb_factor`: `min(max(0.2, 1 - share), 0.9)`.
* `perturb`: a deep copy of the network re-initialised by `weight_init` (orthogonal weights, zero
  biases), then every parameter `p <- factor p + (1 - factor) p_fresh`; the optimizer's state is
  emptied (`optimizer.state = defaultdict(dict)`). The three networks draw independent fresh
  initialisations; the temperature and its optimizer are left alone.

ACE's actor has two head layers (`mean_linear`, `log_std_linear`); ours is one layer of both
halves, so each half is measured and re-drawn as a layer of its own. Our twin critic keeps both
critics' layers stacked, `(n_critics, fan_in, fan_out)`: each critic's layer is one ACE layer.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Iterator
from dataclasses import dataclass

import torch
from torch import nn

from cac_explain.agents.networks import Policy, TwinCritic

MIN_FACTOR, MAX_FACTOR = 0.2, 0.9  # ACE dormant_utils.py perturb_factor's bounds


@dataclass(frozen=True)
class Layer:
    """One of ACE's `nn.Linear` layers as views into our parameters: `weight` shaped
    (out_features, in_features) like nn.Linear's, `bias` (out_features,)."""

    weight: torch.Tensor
    bias: torch.Tensor
    weight_grad: torch.Tensor | None


def actor_layers(actor: Policy) -> list[Layer]:
    """The actor's trunk layers, then the head's mean and log-std halves (ACE's two heads)."""
    linears = [module for module in actor.trunk if isinstance(module, nn.Linear)]
    layers = [Layer(m.weight, m.bias, m.weight.grad) for m in linears]
    head = actor.head
    halves = 2 if actor.distribution == "tanh_gaussian" else 1
    rows = head.out_features // halves
    grads = head.weight.grad.split(rows) if head.weight.grad is not None else [None] * halves
    for weight, bias, grad in zip(
        head.weight.split(rows), head.bias.split(rows), grads, strict=True
    ):
        layers.append(Layer(weight, bias, grad))
    return layers


def critic_layers(critic: TwinCritic) -> list[Layer]:
    """Each critic's layers in order, first critic first (ACE's QNetwork: Q1's, then Q2's)."""
    layers = []
    for index in range(critic.n_critics):
        for weight, bias in zip(critic.weights, critic.biases, strict=True):
            grad = None if weight.grad is None else weight.grad[index].T
            layers.append(Layer(weight[index].T, bias[index, 0], grad))
    return layers


def dormant_share(layers: list[Layer], threshold: float) -> float:
    """Dormant neurons over all neurons (ACE `cal_dormant_grad`): a neuron is dormant when its
    weight gradient's norm is under `threshold` times its layer's mean neuron norm."""
    dormant = total = 0
    for layer in layers:
        if layer.weight_grad is None:
            raise ValueError("the dormant share needs the gradients of the network's last step")
        norms = layer.weight_grad.norm(dim=1)
        dormant += int((norms < threshold * norms.mean()).sum())
        total += norms.numel()
    return dormant / total


def perturb_factor(share: float) -> float:
    """How much of the trained network a reset keeps (ACE `perturb_factor`)."""
    return min(max(MIN_FACTOR, 1.0 - share), MAX_FACTOR)


def _fresh_weights(layers: list[Layer], generator: torch.Generator) -> Iterator[torch.Tensor]:
    for layer in layers:
        fresh = torch.empty(layer.weight.shape, device=layer.weight.device)
        yield nn.init.orthogonal_(fresh, generator=generator)


@torch.no_grad()
def blend_with_fresh_init_(layers: list[Layer], factor: float, generator: torch.Generator) -> None:
    """Every layer <- factor * layer + (1 - factor) * a fresh orthogonal layer with zero bias
    (ACE `perturb` with `weight_init`), in place."""
    for layer, fresh in zip(layers, _fresh_weights(layers, generator), strict=True):
        layer.weight.mul_(factor).add_(fresh, alpha=1.0 - factor)
        layer.bias.mul_(factor)


def clear_optimizer_state(optimizer: torch.optim.Optimizer) -> None:
    """Forget Adam's moments and step counts (ACE: `optimizer.state = defaultdict(dict)`)."""
    optimizer.state = defaultdict(dict)
