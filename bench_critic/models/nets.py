"""Fully connected networks, input/output standardization, and folding it into the weights."""

from __future__ import annotations

import torch
from torch import nn

from bench_critic.standardize import Standardizer


def mlp(n_in: int, n_out: int, hidden: int, layers: int, dropout: float) -> nn.Sequential:
    """``layers`` hidden layers of ``hidden`` ReLU units, each followed by dropout, then a linear output."""
    mods: list[nn.Module] = []
    width = n_in
    for _ in range(layers):
        mods += [nn.Linear(width, hidden), nn.ReLU()]
        if dropout > 0:
            mods.append(nn.Dropout(dropout))
        width = hidden
    mods.append(nn.Linear(width, n_out))
    return nn.Sequential(*mods)


def fold(net: nn.Sequential, inputs: Standardizer, outputs: Standardizer | None) -> nn.Sequential:
    """A copy of ``net`` that takes raw inputs and returns de-standardized outputs.

    The first linear layer absorbs ``(x - mean) / std`` and the last one ``y * std + mean``, so
    prediction costs one bare forward pass: no normalization ops on the hot path.
    """
    import copy

    folded = copy.deepcopy(net)
    linears = [m for m in folded if isinstance(m, nn.Linear)]
    first, last = linears[0], linears[-1]
    with torch.no_grad():
        w = first.weight / inputs.std  # (out, in) / (in,)
        first.bias -= (w * inputs.mean).sum(dim=1)
        first.weight.copy_(w)
        if outputs is not None:
            last.weight.mul_(outputs.std[:, None])
            last.bias.mul_(outputs.std).add_(outputs.mean)
    return folded
