"""What every critic study starts from: the data, the transition model, and Algorithm 1's samples.

H_model trains the transition model (on ``models.data_fraction`` of it). H_critic is cut into the
critics' own training episodes (``critics.data_fraction`` of it, less a held-out test set of
``critics.test_fraction``) and test episodes; Algorithm 1 runs on each, cached by what determines it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bench_critic.critics import algorithm1
from bench_critic.critics.algorithm1 import CriticSamples, generate
from bench_critic.critics.context import CriticContext
from bench_critic.data.store import Collector, Dataset, split_episodes, take_fraction
from bench_critic.hashing import config_hash
from bench_critic.models.fitting import train_val_split, transition_model
from bench_critic.models.transition import TransitionModel
from bench_critic.scenario import Scenario
from bench_critic.seeding import generator
from bench_critic.tracking.atomic import atomic_write

FIELDS = ("state", "action", "steps", "history", "error_future", "error_history", "episode", "start",
          "changes_future", "changes_history")
# Dimensions of each stored array: (N, state), (N, action), (N, n_h, action); every other field is (N,).
NDIM = {"state": 2, "action": 2, "history": 3}
INTEGER_FIELDS = ("steps", "episode", "start", "changes_future", "changes_history")


class SamplesFileError(ValueError):
    """A stored critic-sample file is missing, unreadable or inconsistent (the message says which, on one line)."""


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


def _one_line(err: BaseException) -> str:
    return f"{type(err).__name__}: {' '.join(str(err).split())}"


def read_samples(path: Path) -> CriticSamples:
    """The critic samples stored in ``path``; ``SamplesFileError`` if missing, unreadable or inconsistent."""
    path = Path(path)
    if not path.is_file():
        raise SamplesFileError("missing" if not path.exists() else "not a file")
    try:
        z = np.load(path, allow_pickle=False)
    except Exception as err:  # a damaged archive raises many types (zipfile, zlib, struct, numpy's header parser)
        raise SamplesFileError(f"not a readable npz archive ({_one_line(err)})") from None
    if not isinstance(z, np.lib.npyio.NpzFile):
        raise SamplesFileError("a bare .npy array, not an npz archive of critic samples")
    with z:
        missing = [f for f in FIELDS if f not in z.files]
        if missing:
            raise SamplesFileError(f"missing array(s) {', '.join(missing)}")
        try:
            arrays = {f: z[f] for f in FIELDS}
        except Exception as err:  # a damaged member: bad CRC, truncated data, unreadable header
            raise SamplesFileError(f"unreadable array ({_one_line(err)})") from None
    for f, a in arrays.items():
        if a.ndim != NDIM.get(f, 1) or not np.issubdtype(a.dtype, np.integer if f in INTEGER_FIELDS else np.number):
            raise SamplesFileError(f"array {f} is {a.dtype} of shape {a.shape}, expected {NDIM.get(f, 1)}-D "
                                   f"{'integers' if f in INTEGER_FIELDS else 'numbers'}")
    lengths = {f: len(a) for f, a in arrays.items()}
    if len(set(lengths.values())) > 1:
        raise SamplesFileError("arrays of different lengths (" + ", ".join(f"{f} {n}" for f, n in lengths.items())
                               + ")")
    if arrays["history"].shape[2] != arrays["action"].shape[1]:
        raise SamplesFileError(f"history has {arrays['history'].shape[2]} action columns, action "
                               f"{arrays['action'].shape[1]}")
    return CriticSamples(**arrays)


def load_samples(path: Path) -> CriticSamples | None:
    """The critic samples stored in ``path``, or None if the file is missing, unreadable or inconsistent."""
    try:
        return read_samples(path)
    except SamplesFileError:
        return None


def samples_key(model_key: str | None, episodes, count: int, sc: Scenario, name: str) -> str:
    """Cache key of Algorithm 1's samples: the model, the episodes, the settings and the samples' format."""
    cfg = sc.critics
    return config_hash({"format": algorithm1.FORMAT_VERSION, "model": model_key,
                        "episodes": [int(e) for e in episodes], "count": count, "n_range": list(cfg.n_range),
                        "n_history": cfg.n_history, "seed": sc.seed, "name": name,
                        # only where it is not the paper's, so that the paper's samples keep their keys
                        **({"windows": cfg.windows} if cfg.windows != "all" else {})})


def _fits(samples: CriticSamples, count: int, n_history: int, model: TransitionModel) -> bool:
    """Whether cached samples have the shapes this request makes (a file under its key always should)."""
    return (len(samples) == count and samples.history.shape[1] == n_history
            and samples.state.shape[1] == model.state_dim and samples.action.shape[1] == model.action_dim)


def critic_samples(model: TransitionModel, dataset: Dataset, episodes, count: int, sc: Scenario, name: str,
                   cache_root: str | Path | None) -> CriticSamples:
    """Algorithm 1 on ``episodes`` with ``model``, cached by the model, the episodes and the settings.

    A cached file that is damaged or does not fit the request is ignored and overwritten.
    """
    cfg = sc.critics
    key = samples_key(model.info.get("key"), episodes, count, sc, name)
    path = Path(cache_root) / "critic_data" / f"{key}.npz" if cache_root else None
    if path is not None and path.is_file():
        cached = load_samples(path)
        if cached is not None and _fits(cached, count, cfg.n_history, model):
            return cached
    samples = generate(model, dataset.subset(episodes), count, cfg.n_range, cfg.n_history,
                       generator(sc.seed, f"algorithm1:{name}"), cfg.windows)
    if path is not None:
        _save(path, samples)
    return samples


def critic_split(sc: Scenario, episode_ids) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(the transition model's episodes, the critics' training episodes, their test episodes)."""
    model_eps, critic_eps = split_episodes(episode_ids, sc.data.split.model_fraction, sc.seed)
    model_eps = take_fraction(model_eps, sc.models.data_fraction, sc.seed, "models")
    pool = take_fraction(critic_eps, sc.critics.data_fraction, sc.seed, "critics")
    train_eps, test_eps = train_val_split(pool, sc.critics.test_fraction, sc.seed, "critic-test")
    return model_eps, train_eps, test_eps


def sample_counts(sc: Scenario) -> dict[str, int]:
    """How many Algorithm 1 samples ``prepare`` draws for the critics' training and test sets."""
    return {"train": sc.critics.samples, "test": max(200, sc.critics.samples // 4)}


def prepare(sc: Scenario, cache_root: str | Path, executor=None, progress=None) -> CriticSetup:
    """Collect (or load) the data, fit (or load) the model, and generate (or load) the critic samples."""
    collector = Collector(sc, cache_root, executor, progress)
    dataset = collector.collect()
    key = collector.key  # the simulated data's key, or the imported recording's
    model_eps, train_eps, test_eps = critic_split(sc, dataset.episode_ids)
    model = transition_model(dataset, key, model_eps, sc.models, sc.seed, "single", cache_root)
    counts = sample_counts(sc)
    train = critic_samples(model, dataset, train_eps, counts["train"], sc, "train", cache_root)
    test = critic_samples(model, dataset, test_eps, counts["test"], sc, "test", cache_root)
    return CriticSetup(dataset, model, model_eps, train_eps, test_eps, train, test,
                       {"data": key, "model": model.info.get("key")})


def critic_context(setup: CriticSetup, sc: Scenario, cache_root: str | Path, samples: CriticSamples | None = None,
                   seed: int | None = None) -> CriticContext:
    """What a critic is built from: ``samples`` (default: the training samples), the scenario's critic settings,
    ``seed`` (default: the scenario's), the model, and the ensemble (trained or loaded only if a critic asks)."""

    def ensemble():
        return transition_model(setup.dataset, setup.keys["data"], setup.model_episodes, sc.models, sc.seed, "ensemble",
                                cache_root)

    return CriticContext(setup.train if samples is None else samples, sc.critics, sc.seed if seed is None else seed,
                         setup.model, ensemble, sc.models.mc_dropout.passes)
