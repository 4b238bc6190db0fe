"""The transition model: x_{t+1} = x_t + f(x_t, u_t), one network or an ensemble of them.

Inputs (state, action) are standardized with the training split's statistics and the target is the
standardized state change; both are folded into the weights (``nets.fold``), so ``predict`` is one bare
forward pass. ``members > 1`` is the bootstrapped ensemble; ``mc_rollout`` keeps dropout on (MC-dropout).
Both expose their spread for the self-uncertainty baselines.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TypeVar

import numpy as np
import torch
from pydantic import BaseModel, ValidationError
from torch import nn

from bench_critic.hand.spec import TWO_FINGER_SPEC
from bench_critic.models.config import TransitionConfig
from bench_critic.models.nets import fold, mlp
from bench_critic.models.train import TrainResult, train
from bench_critic.seeding import child_seed
from bench_critic.standardize import NETWORK_FIT, Standardizer
from bench_critic.tracking.atomic import atomic_write, atomic_write_json, read_json_object, sha256_file

WEIGHTS = "weights.pt"
META = "model.json"
Config = TypeVar("Config", bound=BaseModel)


class ModelFileError(ValueError):
    """A saved model is missing, corrupt or does not match its description."""


def check_batch(states, actions, state_dim: int, action_dim: int) -> tuple[np.ndarray, np.ndarray]:
    """``states`` (B, state_dim) and ``actions`` (B, action_dim) as float arrays, or a ValueError saying what is
    wrong."""
    s = np.asarray(states, dtype=np.float64)
    a = np.asarray(actions, dtype=np.float64)
    if s.ndim != 2 or s.shape[1] != state_dim:
        raise ValueError(f"states must have shape (B, {state_dim}), got {s.shape}")
    if a.ndim != 2 or a.shape[1] != action_dim or len(a) != len(s):
        raise ValueError(f"actions must have shape ({len(s)}, {action_dim}), got {a.shape}")
    if not (np.isfinite(s).all() and np.isfinite(a).all()):
        raise ValueError("states and actions must be finite (got NaN or inf)")
    if np.abs(a).max(initial=0.0) > 1.0:
        raise ValueError("actions must lie in [-1, 1]")
    return s, a


def net_dims(net: nn.Module) -> tuple[int, int]:
    """(input, output) sizes of a network of Linear layers."""
    linears = [m for m in net.modules() if isinstance(m, nn.Linear)]
    return linears[0].in_features, linears[-1].out_features


def meta_int(meta: dict, field: str, default: int | None = None) -> int:
    """A positive integer field of a saved model's description; ``ModelFileError`` if absent (without a default)
    or not a positive integer."""
    value = meta.get(field, default)
    if value is None:
        raise ModelFileError(f"{META}: field {field!r} missing")
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ModelFileError(f"{META}: field {field!r} must be a positive integer, got {value!r}")
    return value


def meta_dims(meta: dict) -> tuple[int, int]:
    """(state, action) sizes a saved model describes (files from before the spec: the two-finger hand's)."""
    return meta_int(meta, "state_dim", TWO_FINGER_SPEC.state_dim), meta_int(meta, "action_dim",
                                                                             TWO_FINGER_SPEC.action_dim)


def meta_config(meta: dict, config: type[Config]) -> Config:
    """The network config a saved model describes; ``ModelFileError`` (one line) if it does not validate."""
    try:
        return config.model_validate(meta["config"])
    except ValidationError as err:
        first = err.errors()[0]
        where = ".".join(str(p) for p in first["loc"]) or "config"
        raise ModelFileError(f"{META}: invalid config ({where}: {first['msg']}; {err.error_count()} error(s))"
                             ) from None


def torch_seed(seq: np.random.SeedSequence) -> int:
    """A 63-bit torch seed drawn from a numpy seed stream."""
    return int(seq.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


@dataclass
class FitReport:
    """How each member trained."""

    members: list[TrainResult]

    def summary(self) -> dict:
        return {"members": len(self.members),
                "epochs": [r.epochs for r in self.members],
                "best_epoch": [r.best_epoch for r in self.members],
                "best_val_loss": [round(r.best_val_loss, 6) for r in self.members],
                "seconds": round(sum(r.seconds for r in self.members), 2),
                "samples_per_s": round(float(np.mean([r.samples_per_s for r in self.members])), 1)}


class TransitionModel:
    """One or more folded networks mapping raw (state, action) to the raw state change.

    The state and action sizes are the networks' own (the system spec the data came from).
    """

    def __init__(self, nets: list[nn.Sequential], config: TransitionConfig, info: dict | None = None):
        self.nets = nets
        self.config = config
        self.info = info or {}
        n_in, self.state_dim = net_dims(nets[0])
        self.action_dim = n_in - self.state_dim
        for net in nets:
            net.eval()

    @property
    def members(self) -> int:
        return len(self.nets)

    # ------------------------------------------------------------------ prediction
    def predict(self, states, actions) -> np.ndarray:
        """Next states (B, 4) for a batch; an ensemble predicts its members' mean."""
        s, a = check_batch(states, actions, self.state_dim, self.action_dim)
        x = torch.from_numpy(np.concatenate([s, a], axis=1).astype(np.float32))
        with torch.inference_mode():
            if len(self.nets) == 1:
                delta = self.nets[0](x)
            else:
                delta = torch.stack([net(x) for net in self.nets]).mean(dim=0)
        return s + delta.numpy()

    def predict_members(self, states, actions) -> np.ndarray:
        """Each member's next states, (M, B, 4)."""
        s, a = check_batch(states, actions, self.state_dim, self.action_dim)
        x = torch.from_numpy(np.concatenate([s, a], axis=1).astype(np.float32))
        with torch.inference_mode():
            deltas = torch.stack([net(x) for net in self.nets])
        return s[None] + deltas.numpy()

    def rollout(self, start_states, action_sequences) -> np.ndarray:
        """Open-loop prediction: (B, T + 1, 4) from (B, 4) start states and (B, T, 2) actions.

        An ensemble rolls out its mean prediction (each step feeds the mean back in).
        """
        return self._rollout(start_states, action_sequences, mode="mean")[0]

    def rollout_members(self, start_states, action_sequences) -> np.ndarray:
        """Each member rolled out on its own: (M, B, T + 1, 4)."""
        return self._rollout(start_states, action_sequences, mode="members")

    def mc_rollout(self, start_states, action_sequences, passes: int, seed: int) -> np.ndarray:
        """``passes`` rollouts with dropout active (one mask per pass and step): (P, B, T + 1, 4)."""
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            for net in self.nets:
                net.train()
            try:
                return self._rollout(start_states, action_sequences, mode="mc", passes=passes)
            finally:
                for net in self.nets:
                    net.eval()

    def _rollout(self, start_states, action_sequences, mode: str, passes: int = 1) -> np.ndarray:
        s0 = np.asarray(start_states, dtype=np.float64)
        acts = np.asarray(action_sequences, dtype=np.float64)
        sd, ad = self.state_dim, self.action_dim
        if acts.ndim != 3 or acts.shape[2] != ad or acts.shape[0] != len(s0):
            raise ValueError(f"action_sequences must have shape ({len(s0)}, T, {ad}), got {acts.shape}")
        check_batch(s0, acts[:, 0] if acts.shape[1] else np.zeros((len(s0), ad)), sd, ad)
        if not (np.isfinite(acts).all() and np.abs(acts).max(initial=0.0) <= 1.0):
            raise ValueError("action_sequences must be finite and lie in [-1, 1]")
        b, horizon = acts.shape[:2]
        copies = {"mean": 1, "members": len(self.nets), "mc": passes}[mode]
        s = torch.from_numpy(np.broadcast_to(s0.astype(np.float32), (copies, b, sd)).copy())
        u = torch.from_numpy(acts.astype(np.float32))
        out = torch.empty((copies, b, horizon + 1, sd))
        out[:, :, 0] = s
        net0 = self.nets[0]
        with torch.inference_mode() if mode != "mc" else torch.no_grad():
            for t in range(horizon):
                x = torch.cat([s, u[:, t].expand(copies, b, ad)], dim=2)
                if mode == "mean":
                    delta = torch.stack([net(x[0]) for net in self.nets]).mean(dim=0)[None]
                elif mode == "members":
                    delta = torch.stack([net(x[m]) for m, net in enumerate(self.nets)])
                else:
                    delta = net0(x.reshape(copies * b, -1)).reshape(copies, b, sd)
                s = s + delta
                out[:, :, t + 1] = s
        return out.double().numpy()

    # ------------------------------------------------------------------ persistence
    def save(self, directory: str | Path) -> Path:
        """Write ``weights.pt`` (tensors only) and ``model.json`` (config, checksum, info)."""
        directory = Path(directory)
        state = {f"m{m}.{k}": v.detach().clone() for m, net in enumerate(self.nets)
                 for k, v in net.state_dict().items()}
        return save_weights(directory, state, {"kind": "transition", "members": len(self.nets),
                                               "state_dim": self.state_dim, "action_dim": self.action_dim,
                                               "config": self.config.model_dump(mode="json"), "info": self.info})

    @classmethod
    def load(cls, directory: str | Path) -> TransitionModel:
        """Load a saved model; a missing, corrupt or mismatched file raises ``ModelFileError``."""
        directory = Path(directory)
        meta = read_meta(directory, "transition")
        config = meta_config(meta, TransitionConfig)
        members = meta_int(meta, "members")
        state_dim, action_dim = meta_dims(meta)
        state = read_weights(directory, meta)
        nets = []
        for m in range(members):
            net = mlp(state_dim + action_dim, state_dim, config.hidden, config.layers, config.dropout)
            prefix = f"m{m}."
            try:
                net.load_state_dict({k[len(prefix):]: v for k, v in state.items() if k.startswith(prefix)})
            except RuntimeError as err:
                raise ModelFileError(f"{directory / WEIGHTS}: weights do not fit the described network: "
                                     f"{err}") from None
            nets.append(net)
        return cls(nets, config, meta.get("info", {}))


def save_weights(directory: Path, state: dict[str, torch.Tensor], meta: dict) -> Path:
    """Write ``weights.pt`` (tensors only), then ``model.json`` (``meta`` plus the weights' sha256)."""
    atomic_write(directory / WEIGHTS, lambda p: torch.save(state, p))
    atomic_write_json(directory / META, {**meta, "sha256": sha256_file(directory / WEIGHTS)})
    return directory


def read_meta(directory: Path, kind: str) -> dict:
    """A saved model's description, checked for the fields every model has; ``ModelFileError`` otherwise."""
    path = directory / META
    try:
        meta = read_json_object(path, "model description")
    except ValueError as err:
        raise ModelFileError(f"{path}: {err}") from None
    if meta.get("kind") != kind:
        raise ModelFileError(f"{path}: expected a saved {kind} model, found {meta.get('kind')!r}")
    missing = [f for f in ("config", "sha256") if f not in meta]
    if missing:
        raise ModelFileError(f"{path}: field(s) {', '.join(map(repr, missing))} missing")
    if not isinstance(meta.get("info", {}), dict):
        raise ModelFileError(f"{path}: field 'info' must be an object, got {type(meta['info']).__name__}")
    return meta


def read_weights(directory: Path, meta: dict) -> dict[str, torch.Tensor]:
    path = directory / WEIGHTS
    if not path.is_file():
        raise ModelFileError(f"{path}: weights file missing")
    if sha256_file(path) != meta.get("sha256"):
        raise ModelFileError(f"{path}: checksum mismatch: the weights file is corrupt or was replaced")
    try:
        state = torch.load(path, weights_only=True)
    except Exception as err:  # torch raises several types for a damaged archive
        raise ModelFileError(f"{path}: not a readable weights file ({type(err).__name__}: "
                             f"{' '.join(str(err).split())})") from None
    if not (isinstance(state, dict) and all(isinstance(v, torch.Tensor) for v in state.values())):
        raise ModelFileError(f"{path}: not a dict of tensors (a {type(state).__name__})")
    return state


# ---------------------------------------------------------------------- fitting
def transition_arrays(states: np.ndarray, actions: np.ndarray, next_states: np.ndarray):
    """Float32 tensors of inputs (state, action) and targets (state change)."""
    x = torch.from_numpy(np.concatenate([states, actions], axis=1).astype(np.float32))
    y = torch.from_numpy((next_states - states).astype(np.float32))
    return x, y


def fit_transition(train_xy: tuple[np.ndarray, np.ndarray, np.ndarray], train_episodes: np.ndarray,
                   val_xy: tuple[np.ndarray, np.ndarray, np.ndarray], config: TransitionConfig,
                   seeds: list[np.random.SeedSequence], bootstrap: bool = False) -> tuple[TransitionModel, FitReport]:
    """Train ``len(seeds)`` members on (states, actions, next states) arrays.

    With ``bootstrap`` each member weights every training episode by how often a resample of the
    episodes (with replacement, drawn from that member's seed) picked it.
    """
    x, y = transition_arrays(*train_xy)
    xv, yv = transition_arrays(*val_xy)
    x_std, y_std = Standardizer.fit(x, **NETWORK_FIT), Standardizer.fit(y, **NETWORK_FIT)
    xn, yn, xvn, yvn = x_std.apply(x), y_std.apply(y), x_std.apply(xv), y_std.apply(yv)
    results, nets = [], []
    episodes = np.asarray(train_episodes)
    for seq in seeds:
        weights = None
        if bootstrap:
            rng = np.random.default_rng(child_seed(seq, 1))
            unique = np.unique(episodes)
            counts = np.bincount(rng.integers(0, len(unique), len(unique)), minlength=len(unique))
            per_episode = dict(zip(unique.tolist(), counts.tolist(), strict=True))
            weights = torch.tensor([per_episode[e] for e in episodes.tolist()], dtype=torch.float32)
        res = train(lambda: mlp(x.shape[1], y.shape[1], config.hidden, config.layers, config.dropout),
                    xn, yn, xvn, yvn, config.train, torch_seed(seq), weights=weights)
        results.append(res)
        nets.append(fold(res.net, x_std, y_std))
    return TransitionModel(nets, config), FitReport(results)
