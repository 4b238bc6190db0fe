"""The one training loop: Adam, minibatches, early stopping on held-out data, seeded and deterministic.

Every network of the package (transition members, the failure classifier) trains through ``train``.
Initialization and dropout draw from torch's global generator, so they run inside
``torch.random.fork_rng`` seeded from the caller's stream: nothing leaks out, and the same seed gives
the same weights. Minibatch order comes from an explicit ``torch.Generator``.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import torch
from torch import nn

from bench_critic.models.config import TrainConfig


@dataclass
class TrainResult:
    """The trained network (best epoch's weights) and how training went."""

    net: nn.Module
    best_epoch: int
    best_val_loss: float
    epochs: int
    seconds: float
    samples_per_s: float
    history: list[tuple[float, float]] = field(default_factory=list)  # (train loss, val loss) per epoch


def train(make_net: Callable[[], nn.Module], x: torch.Tensor, y: torch.Tensor, x_val: torch.Tensor,
          y_val: torch.Tensor, config: TrainConfig, seed: int,
          loss_fn: nn.Module | None = None, weights: torch.Tensor | None = None) -> TrainResult:
    """Train ``make_net()`` on (x, y), keeping the weights with the lowest validation loss.

    Args:
        make_net: builds the (untrained) network; called inside the seeded RNG context.
        x, y, x_val, y_val: float tensors (already standardized where that matters).
        config: optimizer and stopping settings.
        seed: seeds initialization, dropout and minibatch order.
        loss_fn: elementwise loss (``reduction="none"``); mean squared error by default.
        weights: optional per-sample weights of the training loss (a bootstrap's multiplicities).
    """
    loss_fn = loss_fn or nn.MSELoss(reduction="none")
    start = time.perf_counter()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        net = make_net()
        order_gen = torch.Generator().manual_seed(seed + 1)
        opt = torch.optim.Adam(net.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        best_state, best_val, best_epoch, stale = copy.deepcopy(net.state_dict()), float("inf"), 0, 0
        history: list[tuple[float, float]] = []
        n = len(x)
        epoch = 0
        for epoch in range(1, config.max_epochs + 1):
            net.train()
            perm = torch.randperm(n, generator=order_gen)
            total = 0.0
            for i in range(0, n, config.batch_size):
                idx = perm[i:i + config.batch_size]
                per_sample = loss_fn(net(x[idx]), y[idx]).mean(dim=1)
                loss = (per_sample * weights[idx]).sum() / weights[idx].sum() if weights is not None \
                    else per_sample.mean()
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            net.eval()
            with torch.no_grad():
                val = float(loss_fn(net(x_val), y_val).mean())
            history.append((total / n, val))
            if val < best_val - 1e-7:
                best_state, best_val, best_epoch, stale = copy.deepcopy(net.state_dict()), val, epoch, 0
            else:
                stale += 1
                if stale >= config.patience:
                    break
        net.load_state_dict(best_state)
        net.eval()
    seconds = time.perf_counter() - start
    return TrainResult(net=net, best_epoch=best_epoch, best_val_loss=best_val, epochs=epoch, seconds=seconds,
                       samples_per_s=n * epoch / max(seconds, 1e-9), history=history)
