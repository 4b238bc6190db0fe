"""Fitting the scenario's models on episode subsets, cached by what determines them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from bench_critic.data.store import Dataset
from bench_critic.hashing import config_hash
from bench_critic.models.classifier import FailureClassifier, fit_classifier
from bench_critic.models.config import ModelsConfig
from bench_critic.models.evaluate import regular_transitions
from bench_critic.models.transition import ModelFileError, TransitionModel, fit_transition
from bench_critic.seeding import generator, stream

VARIANTS = ("single", "ensemble")
# The version of the models this module fits (with models/train.py, transition.py, classifier.py, nets.py), part of
# every model's cache key: bump when the output of this code changes (training, folding, the saved files), so that
# no stale model is reused.
FORMAT_VERSION = 1


def train_val_split(episodes, val_fraction: float, seed: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Hold out a seeded ``val_fraction`` of the training episodes for early stopping (at least one)."""
    ids = np.asarray(sorted(episodes))
    if len(ids) < 2:
        raise ValueError(f"need at least 2 training episodes (one for early stopping), got {len(ids)}")
    perm = generator(seed, f"val:{name}").permutation(ids)
    n_val = min(len(ids) - 1, max(1, int(round(val_fraction * len(ids)))))
    return np.sort(perm[n_val:]), np.sort(perm[:n_val])


def model_key(data_key: str, episodes, what: dict, seed: int) -> str:
    """Cache key of a model: the data, the exact episodes, the config, the seed, torch's release and the format."""
    return config_hash({"format": FORMAT_VERSION, "data": data_key, "episodes": [int(e) for e in np.asarray(episodes)],
                        "model": what, "seed": seed, "torch": torch.__version__})


def _members(config: ModelsConfig, variant: str) -> tuple[int, bool]:
    if variant not in VARIANTS:
        raise ValueError(f"unknown transition variant {variant!r}; expected one of {', '.join(VARIANTS)}")
    return ((config.ensemble.members, config.ensemble.bootstrap) if variant == "ensemble" else (1, False))


def transition_key(data_key: str, episodes, config: ModelsConfig, seed: int, variant: str, name: str = "model") -> str:
    """Cache key of ``transition_model``'s model."""
    members, bootstrap = _members(config, variant)
    what = {"kind": "transition", "variant": variant, "members": members, "bootstrap": bootstrap,
            "config": config.transition.model_dump(mode="json"), "name": name}
    return model_key(data_key, episodes, what, seed)


def classifier_key(data_key: str, episodes, config: ModelsConfig, seed: int, name: str = "classifier") -> str:
    """Cache key of ``failure_classifier``'s classifier."""
    what = {"kind": "classifier", "config": config.classifier.model_dump(mode="json"), "name": name}
    return model_key(data_key, episodes, what, seed)


def _cached(cache_root: str | Path | None, key: str, load):
    """(the model's cache directory or None, the loaded model or None if absent or damaged)."""
    if not cache_root:
        return None, None
    directory = Path(cache_root) / "models" / key
    if (directory / "model.json").is_file():
        try:
            model = load(directory)
        except ModelFileError:
            return directory, None  # damaged: the caller refits and overwrites
        # The key it was found under is the model's key (what the critic samples made with it are keyed by).
        model.info = {**model.info, "key": key}
        return directory, model
    return directory, None


def transition_model(dataset: Dataset, data_key: str, episodes, config: ModelsConfig, seed: int, variant: str,
                     cache_root: str | Path | None, name: str = "model") -> TransitionModel:
    """The transition model of ``variant`` ('single' or 'ensemble') trained on ``episodes``, cached."""
    members, bootstrap = _members(config, variant)
    key = transition_key(data_key, episodes, config, seed, variant, name)
    directory, cached = _cached(cache_root, key, TransitionModel.load)
    if cached is not None:
        return cached
    train_eps, val_eps = train_val_split(episodes, config.transition.train.val_fraction, seed, name)
    tr, va = regular_transitions(dataset.subset(train_eps)), regular_transitions(dataset.subset(val_eps))
    seeds = [stream(seed, f"{name}:{variant}", m) for m in range(members)]
    model, report = fit_transition(tr.xy(), tr.episodes, va.xy(), config.transition, seeds, bootstrap)
    model.info = {"key": key, "variant": variant, "episodes": len(episodes), "transitions": len(tr.states),
                  "fit": report.summary()}
    if directory is not None:
        model.save(directory)
    return model


def failure_classifier(dataset: Dataset, data_key: str, episodes, config: ModelsConfig, seed: int,
                       cache_root: str | Path | None, name: str = "classifier") -> FailureClassifier:
    """The failure classifier trained on all transitions of ``episodes`` (failures included), cached."""
    key = classifier_key(data_key, episodes, config, seed, name)
    directory, cached = _cached(cache_root, key, FailureClassifier.load)
    if cached is not None:
        return cached
    train_eps, val_eps = train_val_split(episodes, config.classifier.train.val_fraction, seed, name)

    def xy(eps):
        d = dataset.subset(eps)
        s, a, _ = d.arrays()
        return s, a, d.table["fail_label"].to_numpy()

    clf, res = fit_classifier(xy(train_eps), xy(val_eps), config.classifier, stream(seed, name))
    clf.info = {"key": key, "episodes": len(episodes), "epochs": res.epochs, "seconds": round(res.seconds, 2)}
    if directory is not None:
        clf.save(directory)
    return clf
