"""Every cached artifact kind, damaged: reported by ``cache verify`` (one line, no traceback) and rebuilt by the
stage that reads it; and every cache key goes stale when the format version of the code that made it is bumped."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch

from bench_critic.cli import main
from bench_critic.critics import algorithm1
from bench_critic.critics import setup as critic_setup
from bench_critic.critics.setup import SamplesFileError, critic_split, load_samples, prepare, read_samples, samples_key
from bench_critic.data import store
from bench_critic.data.store import Collector, data_key
from bench_critic.models import fitting
from bench_critic.models.classifier import FailureClassifier
from bench_critic.models.config import ClassifierConfig
from bench_critic.models.nets import mlp
from bench_critic.models.transition import ModelFileError, TransitionModel
from bench_critic.scenario import load_scenario
from bench_critic.seeding import int_seed
from bench_critic.tracking import cache

from conftest import SCENARIOS

# Four short episodes, a model trained for three epochs, 60 + 200 critic samples: the whole chain in seconds.
TINY = {"data": {"episodes": 4, "max_steps": 60}, "critics": {"samples": 60},
        "models": {"transition": {"train": {"max_epochs": 3}}}}


@pytest.fixture(scope="module")
def tiny():
    return load_scenario(SCENARIOS / "horseshoe.yaml", "quick", overrides=TINY)


@pytest.fixture(scope="module")
def built(tiny, tmp_path_factory):
    """A cache holding every kind of artifact of the tiny scenario, and what ``prepare`` made of it."""
    root = tmp_path_factory.mktemp("tiny-cache")
    return root, prepare(tiny, root)


@pytest.fixture
def copy(built, tmp_path):
    """A private copy of the built cache (each test damages its own)."""
    root, setup = built
    shutil.copytree(root, tmp_path / "cache")
    return tmp_path / "cache", setup


def train_path(root: Path, sc, setup) -> Path:
    key = samples_key(setup.keys["model"], setup.train_episodes, sc.critics.samples, sc, "train")
    return root / "critic_data" / f"{key}.npz"


def model_dir(root: Path, setup) -> Path:
    return root / "models" / setup.keys["model"]


def episodes_dir(root: Path, sc) -> Path:
    return root / "episodes" / data_key(sc)


def problems_of(root: Path, path: Path) -> list[str]:
    [entry] = [e for e in cache.entries(root) if e.path == path]
    return cache.verify(entry)


def cli_verify(root: Path, capsys) -> tuple[int, str]:
    code = main(["cache", "verify", "--cache-dir", str(root)])
    captured = capsys.readouterr()
    assert "Traceback" not in captured.out + captured.err
    return code, captured.out


def assert_reported(root: Path, path: Path, kind: str, reason: str, capsys) -> None:
    """``verify`` names the damage (one line), and ``bench-critic cache verify`` prints it and exits 1."""
    problems = problems_of(root, path)
    assert len(problems) == 1 and reason in problems[0] and "\n" not in problems[0], problems
    code, out = cli_verify(root, capsys)
    key = path.stem if path.is_file() else path.name
    assert code == 1
    assert f"{kind}/{key}: BAD: " in out and reason in out and "1 bad entries" in out


def assert_intact(root: Path, capsys) -> None:
    code, out = cli_verify(root, capsys)
    assert code == 0 and "every entry intact" in out, out


def test_the_built_cache_verifies(built, capsys):
    root, _ = built
    assert {e.kind for e in cache.entries(root)} == set(cache.KINDS)
    assert_intact(root, capsys)


# ---------------------------------------------------------------------- critic samples
def _truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[: path.stat().st_size // 2])


def _random_bytes(path: Path) -> None:
    path.write_bytes(np.random.default_rng(0).bytes(4096))


def _empty(path: Path) -> None:
    path.write_bytes(b"")


def _rewrite(path: Path, change) -> None:
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    change(arrays)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)


def _missing_array(path: Path) -> None:
    _rewrite(path, lambda a: a.pop("history"))


def _mismatched_lengths(path: Path) -> None:
    _rewrite(path, lambda a: a.update(error_future=a["error_future"][:-3]))


def _wrong_shape(path: Path) -> None:
    _rewrite(path, lambda a: a.update(state=a["state"].ravel()))


def _bare_npy(path: Path) -> None:
    with open(path, "wb") as fh:
        np.save(fh, np.zeros(3))


@pytest.mark.parametrize("damage, reason", [
    (_truncate, "not a readable npz archive (BadZipFile"),
    (_random_bytes, "not a readable npz archive"),
    (_empty, "not a readable npz archive (EOFError"),
    (_missing_array, "missing array(s) history"),
    (_mismatched_lengths, "arrays of different lengths (state 60, action 60, steps 60, history 60, error_future 57"),
    (_wrong_shape, "array state is float64 of shape (240,), expected 2-D numbers"),
    (_bare_npy, "a bare .npy array, not an npz archive"),
])
def test_damaged_critic_samples_are_reported_and_rebuilt(tiny, copy, capsys, damage, reason):
    root, setup = copy
    path = train_path(root, tiny, setup)
    damage(path)
    assert_reported(root, path, "critic_data", reason, capsys)
    with pytest.raises(SamplesFileError, match=re.escape(reason.split(" (")[0])):
        read_samples(path)
    assert load_samples(path) is None  # what the pipeline sees: absent
    again = prepare(tiny, root)  # the stage that reads it regenerates it (same seed, same samples)
    for field in critic_setup.FIELDS:
        assert np.array_equal(getattr(again.train, field), getattr(setup.train, field)), field
    assert load_samples(path) is not None
    assert_intact(root, capsys)


def test_samples_that_do_not_fit_the_request_are_regenerated(tiny, copy):
    root, setup = copy
    path = train_path(root, tiny, setup)
    _rewrite(path, lambda a: a.update({k: v[:-1] for k, v in a.items()}))  # consistent, one sample short
    assert load_samples(path) is not None
    again = prepare(tiny, root)
    assert len(again.train) == tiny.critics.samples and len(load_samples(path)) == tiny.critics.samples


def test_no_byte_damage_of_a_samples_file_escapes_as_another_error(tiny, copy):
    root, setup = copy
    path = train_path(root, tiny, setup)
    raw = path.read_bytes()
    rng = np.random.default_rng(1)
    for cut in rng.integers(0, len(raw), 15):
        path.write_bytes(raw[:cut])
        assert load_samples(path) is None
    for _ in range(25):
        flipped = bytearray(raw)
        for i in rng.integers(0, len(raw), 4):
            flipped[i] ^= 0xFF
        path.write_bytes(bytes(flipped))
        loaded = load_samples(path)  # None, or (a flip in an unchecked header field) the same samples
        assert loaded is None or np.array_equal(loaded.error_future, setup.train.error_future)
        assert isinstance(problems_of(root, path), list)


# ---------------------------------------------------------------------- episodes
def test_a_truncated_episode_file_is_reported_and_rerun(tiny, copy, capsys):
    root, setup = copy
    directory = episodes_dir(root, tiny)
    episode = directory / "ep_000001.parquet"
    episode.write_bytes(episode.read_bytes()[:-40])
    assert_reported(root, directory, "episodes", "ep_000001.parquet: corrupt or partial", capsys)
    assert store.read_episode(episode, 1) is None
    (directory / f"dataset-{tiny.data.episodes}.json").unlink()  # the consolidated table gone: episodes are read
    col = Collector(tiny, root)
    assert col.collect().table.equals(setup.dataset.table)
    assert col.stats["episodes_run"] == 1  # only the damaged one
    assert_intact(root, capsys)


def test_a_dataset_whose_sha_differs_is_reported_and_rebuilt(tiny, copy, capsys):
    root, setup = copy
    directory = episodes_dir(root, tiny)
    table = directory / f"dataset-{tiny.data.episodes}.parquet"
    raw = bytearray(table.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    table.write_bytes(bytes(raw))
    assert_reported(root, directory, "episodes", f"{table.name}: sha256 differs from dataset-4.json", capsys)
    col = Collector(tiny, root)
    assert col.load_complete() is None
    assert col.collect().table.equals(setup.dataset.table)
    assert col.stats["episodes_run"] == 0  # consolidated again from the intact episode files
    assert_intact(root, capsys)


@pytest.mark.parametrize("text, reason", [
    ("[1, 2]", "dataset-4.json: not a dataset description (a JSON list, not an object)"),
    ('{"episodes": 4}', "dataset-4.json: no sha256 of its table"),
    ('{"sha256": ', "dataset-4.json: cannot read the dataset description (Expecting value"),
])
def test_a_damaged_dataset_description_is_reported_and_rebuilt(tiny, copy, capsys, text, reason):
    root, setup = copy
    directory = episodes_dir(root, tiny)
    (directory / "dataset-4.json").write_text(text)
    assert_reported(root, directory, "episodes", reason, capsys)
    col = Collector(tiny, root)
    assert col.load_complete() is None
    assert col.collect().table.equals(setup.dataset.table) and col.stats["episodes_run"] == 0
    assert_intact(root, capsys)


def test_damaged_arcs_are_reported_and_recomputed(tiny, copy, capsys):
    root, _ = copy
    directory = episodes_dir(root, tiny)
    good = store.read_arcs(directory / "arcs.parquet")
    (directory / "arcs.parquet").write_bytes(b"PAR1 not really")
    assert_reported(root, directory, "episodes", "arcs.parquet: corrupt or partial", capsys)
    assert Collector(tiny, root).arcs().equals(good)
    assert_intact(root, capsys)


# ---------------------------------------------------------------------- models
def _edit_meta(directory: Path, change) -> None:
    meta = json.loads((directory / "model.json").read_text())
    meta = change(meta)
    (directory / "model.json").write_text(json.dumps(meta))


def _drop(*fields):
    return lambda m: {k: v for k, v in m.items() if k not in fields}


def _tensor_weights(directory: Path) -> None:
    from bench_critic.tracking.atomic import sha256_file

    torch.save(torch.zeros(3), directory / "weights.pt")
    _edit_meta(directory, lambda m: {**m, "sha256": sha256_file(directory / "weights.pt")})


MODEL_DAMAGE = [
    (lambda d: (d / "weights.pt").write_bytes(b"not a torch file"),
     "weights.pt: checksum mismatch: the weights file is corrupt or was replaced"),
    (lambda d: (d / "weights.pt").unlink(), "weights.pt: weights file missing"),
    (_tensor_weights, "weights.pt: not a dict of tensors (a Tensor)"),
    (lambda d: _edit_meta(d, _drop("config")), "model.json: field(s) 'config' missing"),
    (lambda d: _edit_meta(d, _drop("members")), "model.json: field 'members' missing"),
    (lambda d: _edit_meta(d, lambda m: {**m, "members": "one"}),
     "model.json: field 'members' must be a positive integer, got 'one'"),
    (lambda d: _edit_meta(d, lambda m: {**m, "state_dim": 0}),
     "model.json: field 'state_dim' must be a positive integer, got 0"),
    (lambda d: _edit_meta(d, lambda m: {**m, "config": {**m["config"], "hidden": -1}}),
     "model.json: invalid config (hidden: Input should be greater than 0"),
    (lambda d: _edit_meta(d, lambda m: {**m, "info": [1]}), "model.json: field 'info' must be an object, got list"),
    (lambda d: _edit_meta(d, lambda m: [m]), "model.json: not a model description (a JSON list, not an object)"),
    (lambda d: (d / "model.json").write_text("{"), "model.json: cannot read the model description"),
]


@pytest.mark.parametrize("damage, reason", MODEL_DAMAGE)
def test_a_damaged_transition_model_is_reported_and_refitted(tiny, copy, capsys, damage, reason):
    root, setup = copy
    directory = model_dir(root, setup)
    damage(directory)
    assert_reported(root, directory, "models", reason, capsys)
    with pytest.raises(ModelFileError):
        TransitionModel.load(directory)
    again = prepare(tiny, root)  # refitted (same seed, same weights) and saved over the damaged files
    s, a, _ = setup.dataset.arrays()
    assert np.array_equal(again.model.predict(s[:50], a[:50]), setup.model.predict(s[:50], a[:50]))
    assert TransitionModel.load(directory).info["key"] == setup.keys["model"]
    assert_intact(root, capsys)


@pytest.mark.parametrize("damage, reason", [MODEL_DAMAGE[0], MODEL_DAMAGE[3], MODEL_DAMAGE[7]])
def test_a_damaged_classifier_is_reported(copy, capsys, damage, reason):
    root, _ = copy
    directory = root / "models" / "0123456789abcdef"
    cfg = ClassifierConfig(hidden=8, layers=1)
    FailureClassifier(mlp(6, 1, cfg.hidden, cfg.layers, cfg.dropout), cfg, 4).save(directory)
    assert problems_of(root, directory) == []
    damage(directory)
    assert_reported(root, directory, "models", reason, capsys)
    assert fitting._cached(root, directory.name, FailureClassifier.load) == (directory, None)  # refit by the caller


def test_a_model_found_under_a_key_carries_that_key(tiny, copy):
    root, setup = copy
    _edit_meta(model_dir(root, setup), lambda m: {**m, "info": {**m["info"], "key": "somewhere-else"}})
    again = prepare(tiny, root)
    assert again.model.info["key"] == setup.keys["model"]  # so the critic samples keyed by it are found
    assert np.array_equal(again.train.error_future, setup.train.error_future)


# ---------------------------------------------------------------------- stale keys after a version bump
def test_episodes_go_stale_when_their_format_version_is_bumped(tiny, copy, monkeypatch):
    root, _ = copy
    old = data_key(tiny)
    monkeypatch.setattr(store, "FORMAT_VERSION", 2)
    assert data_key(tiny) != old
    col = Collector(tiny, root)
    assert col.load_complete() is None
    col.collect()
    assert col.stats["episodes_run"] == tiny.data.episodes  # nothing of the old key's reused
    assert {p.name for p in (root / "episodes").iterdir()} == {old, data_key(tiny)}


def test_models_go_stale_when_their_format_version_is_bumped(tiny, copy, monkeypatch):
    root, setup = copy
    model_eps = setup.model_episodes
    old = fitting.transition_key(data_key(tiny), model_eps, tiny.models, tiny.seed, "single")
    assert old == setup.keys["model"]
    old_clf = fitting.classifier_key(data_key(tiny), model_eps, tiny.models, tiny.seed)
    old_samples = samples_key(old, setup.train_episodes, tiny.critics.samples, tiny, "train")
    monkeypatch.setattr(fitting, "FORMAT_VERSION", 2)
    new = fitting.transition_key(data_key(tiny), model_eps, tiny.models, tiny.seed, "single")
    assert new != old and fitting.classifier_key(data_key(tiny), model_eps, tiny.models, tiny.seed) != old_clf
    assert samples_key(new, setup.train_episodes, tiny.critics.samples, tiny, "train") != old_samples  # the chain
    fits, generated = _count_calls(monkeypatch, fitting, "fit_transition"), _count_calls(monkeypatch, critic_setup,
                                                                                          "generate")
    again = prepare(tiny, root)
    assert fits == [1] and generated == [2]  # the model refitted, its critic samples regenerated
    assert again.model.info["key"] == new and (root / "models" / new / "model.json").is_file()
    assert (root / "models" / old / "model.json").is_file()  # the stale entry is left for gc, not used


def test_critic_samples_go_stale_when_their_format_version_is_bumped(tiny, copy, monkeypatch):
    root, setup = copy
    old = samples_key(setup.keys["model"], setup.train_episodes, tiny.critics.samples, tiny, "train")
    monkeypatch.setattr(algorithm1, "FORMAT_VERSION", 2)
    new = samples_key(setup.keys["model"], setup.train_episodes, tiny.critics.samples, tiny, "train")
    assert new != old
    fits, generated = _count_calls(monkeypatch, fitting, "fit_transition"), _count_calls(monkeypatch, critic_setup,
                                                                                          "generate")
    prepare(tiny, root)
    assert fits == [0] and generated == [2]  # the model reused, the samples regenerated
    assert (root / "critic_data" / f"{new}.npz").is_file() and (root / "critic_data" / f"{old}.npz").is_file()


def _count_calls(monkeypatch, module, name: str) -> list[int]:
    calls = [0]
    real = getattr(module, name)

    def counted(*args, **kwargs):
        calls[0] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, counted)
    return calls


def test_prepare_and_the_migration_helpers_agree(tiny, built):
    _, setup = built
    model_eps, train_eps, test_eps = critic_split(tiny, setup.dataset.episode_ids)
    assert np.array_equal(model_eps, setup.model_episodes) and np.array_equal(train_eps, setup.train_episodes)
    assert np.array_equal(test_eps, setup.test_episodes)
    assert critic_setup.sample_counts(tiny) == {"train": len(setup.train), "test": len(setup.test)}


# ---------------------------------------------------------------------- seeds of the studies
def test_study_seeds_come_from_named_streams(tiny, built, monkeypatch):
    from bench_critic.experiments import critic_sweep, model_sweep

    root, _ = built
    for seed in (0, 1, 7):
        cells = {name: [int_seed(seed, name, s) for s in range(3)] for name in ("model_sweep", "critic_sweep")}
        every = [*cells["model_sweep"], *cells["critic_sweep"]]
        assert len(set(every)) == 6 and seed not in every and all(0 <= s < 2**32 for s in every)
        assert int_seed(seed, "model_sweep", 0) == cells["model_sweep"][0]  # reproducible

    class Stop(Exception):
        pass

    seen = {}

    def capture(key, position):
        def fake(*args, **kwargs):
            seen[key] = args[position]
            raise Stop

        return fake

    monkeypatch.setattr(model_sweep, "transition_model", capture("model", 4))
    monkeypatch.setattr(critic_sweep, "critic_context", capture("critic", 4))
    with pytest.raises(Stop):
        model_sweep.run_cell(model_sweep.Cell(tiny, str(root), 1.0, 0))
    with pytest.raises(Stop):
        critic_sweep.run_cell(critic_sweep.Cell(tiny, str(root), 1.0, 0, ("CRITIC",)))
    assert seen == {"model": int_seed(tiny.seed, "model_sweep", 0), "critic": int_seed(tiny.seed, "critic_sweep", 0)}
