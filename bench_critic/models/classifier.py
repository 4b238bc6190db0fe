"""The failure classifier: probability that a transition from (state, action) fails."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torch import nn

from bench_critic.models.config import ClassifierConfig
from bench_critic.models.nets import fold, mlp
from bench_critic.models.train import TrainResult, train
from bench_critic.models.transition import (
    WEIGHTS,
    ModelFileError,
    check_batch,
    meta_config,
    meta_dims,
    net_dims,
    read_meta,
    read_weights,
    save_weights,
    torch_seed,
)
from bench_critic.standardize import NETWORK_FIT, Standardizer


class FailureClassifier:
    """A folded network returning the failure logit; ``prob`` is its sigmoid."""

    def __init__(self, net: nn.Sequential, config: ClassifierConfig, state_dim: int, info: dict | None = None):
        self.net = net.eval()
        self.config = config
        self.info = info or {}
        self.state_dim = state_dim
        self.action_dim = net_dims(net)[0] - state_dim

    def prob(self, states, actions) -> np.ndarray:
        """Failure probabilities (B,) for a batch of transitions."""
        s, a = check_batch(states, actions, self.state_dim, self.action_dim)
        x = torch.from_numpy(np.concatenate([s, a], axis=1).astype(np.float32))
        with torch.inference_mode():
            return torch.sigmoid(self.net(x)[:, 0]).double().numpy()

    def save(self, directory: str | Path) -> Path:
        directory = Path(directory)
        state = {k: v.detach().clone() for k, v in self.net.state_dict().items()}
        return save_weights(directory, state, {"kind": "classifier", "config": self.config.model_dump(mode="json"),
                                               "state_dim": self.state_dim, "action_dim": self.action_dim,
                                               "info": self.info})

    @classmethod
    def load(cls, directory: str | Path) -> FailureClassifier:
        directory = Path(directory)
        meta = read_meta(directory, "classifier")
        config = meta_config(meta, ClassifierConfig)
        state_dim, action_dim = meta_dims(meta)
        net = mlp(state_dim + action_dim, 1, config.hidden, config.layers, config.dropout)
        try:
            net.load_state_dict(read_weights(directory, meta))
        except RuntimeError as err:
            raise ModelFileError(f"{directory / WEIGHTS}: weights do not fit the described network: {err}") from None
        return cls(net, config, state_dim, meta.get("info", {}))


def fit_classifier(train_xy: tuple[np.ndarray, np.ndarray, np.ndarray], val_xy: tuple[np.ndarray, ...],
                   config: ClassifierConfig, seed: np.random.SeedSequence) -> tuple[FailureClassifier, TrainResult]:
    """Train on (states, actions, labels) with the positive class weighted by the negative/positive ratio."""
    def tensors(states, actions, labels):
        x = torch.from_numpy(np.concatenate([states, actions], axis=1).astype(np.float32))
        return x, torch.from_numpy(np.asarray(labels, dtype=np.float32))[:, None]

    x, y = tensors(*train_xy)
    xv, yv = tensors(*val_xy)
    positives = float(y.sum())
    if positives == 0 or positives == len(y):
        raise ValueError("the failure classifier needs both failing and non-failing transitions to train on")
    # Failures are rare (~1 % of transitions): weight them so both classes count equally.
    pos_weight = torch.tensor([(len(y) - positives) / positives])
    loss = nn.BCEWithLogitsLoss(reduction="none", pos_weight=pos_weight)
    x_std = Standardizer.fit(x, **NETWORK_FIT)
    res = train(lambda: mlp(x.shape[1], 1, config.hidden, config.layers, config.dropout),
                x_std.apply(x), y, x_std.apply(xv), yv, config.train, torch_seed(seed), loss_fn=loss)
    return FailureClassifier(fold(res.net, x_std, None), config, state_dim=train_xy[0].shape[1]), res


def roc_auc(scores: np.ndarray, labels: np.ndarray, weights: np.ndarray | None = None) -> float:
    """Area under the ROC curve: P(score of a positive > score of a negative) + 0.5 P(tie) over (``weights``-
    weighted) pairs -- the Mann-Whitney statistic; NaN without both classes."""
    scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
    w = np.ones(len(scores)) if weights is None else np.asarray(weights, float)
    pos, neg = w * labels, w * ~labels
    if pos.sum() == 0 or neg.sum() == 0:
        return float("nan")
    order = np.argsort(scores, kind="stable")
    _, start = np.unique(scores[order], return_index=True)  # groups of tied scores, ascending
    pos_g, neg_g = np.add.reduceat(pos[order], start), np.add.reduceat(neg[order], start)
    below = np.concatenate([[0.0], np.cumsum(neg_g)[:-1]])  # negatives with a strictly lower score
    return float((pos_g * (below + 0.5 * neg_g)).sum() / (pos.sum() * neg.sum()))
