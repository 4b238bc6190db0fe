"""What every critic study starts from: the data, the transition model, and Algorithm 1's samples.

H_model trains the transition model (on ``models.data_fraction`` of it). H_critic is cut into the
critics' own training episodes (``critics.data_fraction`` of it, less a held-out test set of
``critics.test_fraction``) and test episodes; Algorithm 1 runs on each, cached by what determines it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench_critic.critics.algorithm1 import CriticSamples, generate
from bench_critic.critics.registry import CriticContext
from bench_critic.data.store import Collector, Dataset, data_key, split_episodes, take_fraction
from bench_critic.hashing import config_hash
from bench_critic.models.fitting import train_val_split, transition_model
from bench_critic.models.transition import TransitionModel
from bench_critic.scenario import Scenario
from bench_critic.seeding import generator
from bench_critic.tracking.atomic import atomic_write

FIELDS = ("state", "action", "steps", "history", "error_future", "error_history", "episode", "start",
          "changes_future", "changes_history")


@dataclass
class CriticSetup:
    dataset: Dataset
    model: TransitionModel
    model_episodes: np.ndarray
    train_episodes: np.ndarray
    test_episodes: np.ndarray
    train: CriticSamples
    test: CriticSamples
    keys: dict


def _save(path: Path, samples: CriticSamples) -> None:
    def write(p: Path) -> None:
        with open(p, "wb") as fh:
            np.savez(fh, **{f: getattr(samples, f) for f in FIELDS})

    atomic_write(path, write)


def load_samples(path: Path) -> CriticSamples | None:
    """The critic samples stored in ``path``, or None if the file is missing, unreadable or inconsistent."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {f: z[f] for f in FIELDS}
    except (OSError, KeyError, ValueError):
        return None
    n = len(arrays["steps"])
    if any(len(v) != n for v in arrays.values()):
        return None
    return CriticSamples(**arrays)


def critic_samples(model: TransitionModel, dataset: Dataset, episodes, count: int, sc: Scenario, name: str,
                   cache_root: str | Path | None) -> CriticSamples:
    """Algorithm 1 on ``episodes`` with ``model``, cached by the model, the episodes and the settings."""
    cfg = sc.critics
    key = config_hash({"model": model.info.get("key"), "episodes": [int(e) for e in episodes], "count": count,
                       "n_range": list(cfg.n_range), "n_history": cfg.n_history, "seed": sc.seed, "name": name})
    path = Path(cache_root) / "critic_data" / f"{key}.npz" if cache_root else None
    if path is not None and path.is_file():
        cached = load_samples(path)
        if cached is not None and len(cached) == count:
            return cached
    samples = generate(model, dataset.subset(episodes), count, cfg.n_range, cfg.n_history,
                       generator(sc.seed, f"algorithm1:{name}"))
    if path is not None:
        _save(path, samples)
    return samples


def prepare(sc: Scenario, cache_root: str | Path, executor=None, progress=None) -> CriticSetup:
    """Collect (or load) the data, fit (or load) the model, and generate (or load) the critic samples."""
    collector = Collector(sc, cache_root, executor, progress)
    dataset = collector.collect()
    key = data_key(sc)
    model_eps, critic_eps = split_episodes(dataset.episode_ids, sc.data.split.model_fraction, sc.seed)
    model_eps = take_fraction(model_eps, sc.models.data_fraction, sc.seed, "models")
    model = transition_model(dataset, key, model_eps, sc.models, sc.seed, "single", cache_root)
    pool = take_fraction(critic_eps, sc.critics.data_fraction, sc.seed, "critics")
    train_eps, test_eps = train_val_split(pool, sc.critics.test_fraction, sc.seed, "critic-test")
    n_test = max(200, sc.critics.samples // 4)
    train = critic_samples(model, dataset, train_eps, sc.critics.samples, sc, "train", cache_root)
    test = critic_samples(model, dataset, test_eps, n_test, sc, "test", cache_root)
    return CriticSetup(dataset, model, model_eps, train_eps, test_eps, train, test,
                       {"data": key, "model": model.info.get("key")})


def critic_context(setup: CriticSetup, sc: Scenario, cache_root: str | Path, samples: CriticSamples | None = None,
                   seed: int | None = None) -> CriticContext:
    """What a critic is built from: ``samples`` (default: the training samples), the scenario's critic settings,
    ``seed`` (default: the scenario's), the model, and the ensemble (trained or loaded only if a critic asks)."""

    def ensemble():
        return transition_model(setup.dataset, data_key(sc), setup.model_episodes, sc.models, sc.seed, "ensemble",
                                cache_root)

    return CriticContext(setup.train if samples is None else samples, sc.critics, sc.seed if seed is None else seed,
                         setup.model, ensemble, sc.models.mc_dropout.passes)
