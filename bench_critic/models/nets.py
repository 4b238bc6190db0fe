"""Fully connected networks, input/output standardization, and folding it into the weights."""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn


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


@dataclass(frozen=True)
class Standardizer:
    """Per-column mean and standard deviation (columns with no spread get a scale of 1)."""

    mean: torch.Tensor
    std: torch.Tensor

    @classmethod
    def fit(cls, x: torch.Tensor) -> Standardizer:
        std = x.std(dim=0)
        return cls(x.mean(dim=0), torch.where(std > 1e-8, std, torch.ones_like(std)))

    def apply(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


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
