"""The authors' real Model-T42 recordings (``testpaths_*.pkl``, ``manual_path_*.pkl``) as an episode store.

Sources (``avishais/t42_autonomous_system``; docs/real_t42.md lists the files, their commit and sha256):

- ``testpaths_<object>_d_v0.pkl``: ``[action_seqs, states, name, success_flags]``; ``action_seqs[i]`` is
  (N_i, 2), ``states[i]`` is (M_i, 13), one row per 10 Hz recorder tick; a False flag marks a failed rollout
  (the dropped one also has M_i < N_i).
- ``manual_path_<object>_<k>.pkl``: ``[states (N, 13), actions (N, 2)]``, keyboard-driven, no flag.

The file's kind is read from its content, never from its name. The mapping, row by row:

===================  ===========================================================================
ours                 from the recording
===================  ===========================================================================
control step         4 recorder rows (10 Hz) = one actuator command (the authors' actor calls
                     ``MoveGripper`` at 2.5 Hz with the latest action). At 10 Hz 3 of 4 rows carry no
                     new command and the camera repeats itself in 47 % of the rows (21-59 % per file), so a 10 Hz
                     transition mostly shows no motion or pixel jitter; steps start at row 0.
``x_mm``, ``y_mm``   columns 0-1 (mm, the authors' camera frame, kept as is): the mean of the step's
                     *fresh* camera readings -- a row whose (x, y) equals the previous row's is a
                     repeated frame and is not a reading. A step without one (camera stall) is
                     interpolated linearly between its neighbours (at the end: the last reading).
``load_left_n``      ``+load1 * LOAD_SCALE`` (column 11, raw servo units, positive when pulling)
``load_right_n``     ``-load2 * LOAD_SCALE`` (column 12, raw servo units, negative when pulling):
                     both positive when the finger pulls. The units are not newtons: ``LOAD_SCALE``
                     = 15/280 maps the real hand's pre-overload threshold (|load| > 280 units, the
                     authors' ``hand.py``) onto our simulated hand's overload (15 N). A reading of
                     exactly 0 is a sensor dropout (it appears amid readings of -5 to -25) and is
                     not averaged; a step whose readings are all 0 reads 0.
``u_left``,          action columns 0, 1 times ``ACTION_SCALE`` = 1/1.5: the recordings use
``u_right``          (+-1, +-1), (+-1.5, 0), (0, +-1.5) and (0, 0); 1.5 becomes 1, ratios are kept.
                     A step's action is the command at its first row. Actuator 0 / load 1 is
                     "left": in our hand's orientation (the camera frame turned 180 degrees:
                     closing both moves the object to lower camera y, (-1, 1) to higher camera x)
                     it is the finger our hand calls left.
``failure``          testpaths: flag False -> ``overload`` if a final-step |load| exceeds 280
                     units, else ``drop``. manual paths (no flag, inferred): ``overload`` likewise,
                     else ``drop`` when the file ends in >= ``DROP_FROZEN_ROWS`` rows of one camera
                     position (the authors' drop detector needs 7 consecutive "dropped" ticks and
                     the recorder stops at a failure), else ``none`` (the user saved mid-motion).
frozen tail          a drop ends in rows repeating the last camera frame (the marker is gone); they
                     are cut after the first of them, which is the last observation.
angle (column 2)     not in our state; unwrapped (it wraps at +-pi) and kept per step in
                     ``steps.parquet``, with the finger markers (columns 3-10, metres -> mm; a
                     coordinate beyond ``PLACEHOLDER_MARKER_M`` is a lost marker -> NaN).
===================  ===========================================================================

The output directory holds what a collection writes (``ep_*.parquet``, ``dataset-N.parquet``, its
``dataset-N.json`` written last) plus ``arcs.parquet`` (the recorded one-in/one-out segments that start at
the grasp, not quasi-static arcs) and ``steps.parquet`` (per step: source file, rows, angle, markers).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from bench_critic.hashing import config_hash
from bench_critic.real.unpickle import MAX_BYTES, load_restricted
from bench_critic.tracking.atomic import atomic_write, atomic_write_json, sha256_file
from bench_critic.tracking.provenance import provenance as code_provenance

if TYPE_CHECKING:
    import pandas as pd

# pandas, the store and the hand (pybullet) are imported where they are used -- not even for types, since what the
# command line imports must import no heavy library (tests/test_architecture.py) -- so that the command line can
# import this module for its parser.

SYSTEM = "t42-recorded"
IMPORT_FORMAT = 1  # bump when this mapping changes what it writes (part of the dataset key)
ROWS_PER_STEP = 4  # 10 Hz recorder rows per 2.5 Hz actuator command
ACTION_SCALE = 1 / 1.5
MAX_LOAD_UNITS = 280.0  # the authors' pre-overload threshold (hand.py ``max_load``)
LOAD_SCALE = 15.0 / MAX_LOAD_UNITS
PLACEHOLDER_MARKER_M = 0.5  # lost markers read 1.0864 m; real ones lie within 0.12 m
DROP_FROZEN_ROWS = 7
STATE_WIDTH = 13
X, Y, ANGLE, LOAD1, LOAD2 = 0, 1, 2, 11, 12
MARKERS = slice(3, 11)
MARKER_NAMES = tuple(f"marker{i}_{c}_mm" for i in range(4) for c in "xy")
# Where the authors keep each kind of file (used for provenance when only the repository is given).
REPO_DIRS = {"testpaths": "hand_control/data/dataset", "manual": "rollout_t42/manual_rolls"}
DEFAULT_ROOT = Path(os.environ.get("BENCH_CRITIC_CACHE", ".cache/bench-critic")) / "recorded"


class RecordingError(ValueError):
    """A recording whose content does not have the expected format (names the file and the field)."""


@dataclass(frozen=True)
class RawEpisode:
    """One recorded episode as the file holds it."""

    source: int  # index of its file in the import
    index: int  # its index within the file
    states: np.ndarray  # (M, 13)
    actions: np.ndarray  # (N, 2)
    success: bool | None  # the file's flag; None where the file has none


def _array(path, field: str, value, width: int) -> np.ndarray:
    if not isinstance(value, np.ndarray) or value.ndim != 2 or value.shape[1] != width or value.dtype.kind not in "iuf":
        got = f"shape {value.shape}, dtype {value.dtype}" if isinstance(value, np.ndarray) else type(value).__name__
        raise RecordingError(f"{path}: {field}: expected a numeric (rows, {width}) array, got {got}")
    out = value.astype(float)
    if not np.isfinite(out).all():
        raise RecordingError(f"{path}: {field}: holds non-finite values")
    return out


def read_recording(path: str | Path, source: int = 0, max_bytes: int = MAX_BYTES) -> tuple[str, list[RawEpisode]]:
    """The kind (``testpaths`` or ``manual``) and the episodes of one recording file, validated."""
    obj = load_restricted(path, max_bytes)
    if isinstance(obj, list | tuple) and len(obj) == 4:
        actions, states, _name, flags = obj
        for field, value in (("action_seqs", actions), ("states", states), ("success_flags", flags)):
            if not isinstance(value, list | tuple):
                raise RecordingError(f"{path}: {field}: expected a list, got {type(value).__name__}")
        if not len(actions) == len(states) == len(flags):
            raise RecordingError(f"{path}: action_seqs, states and success_flags differ in length "
                                 f"({len(actions)}, {len(states)}, {len(flags)})")
        episodes = []
        for i, (a, s, f) in enumerate(zip(actions, states, flags, strict=True)):
            if not isinstance(f, bool | np.bool_):
                raise RecordingError(f"{path}: success_flags[{i}]: expected a bool, got {type(f).__name__}")
            episodes.append(RawEpisode(source, i, _array(path, f"states[{i}]", s, STATE_WIDTH),
                                       _array(path, f"action_seqs[{i}]", a, 2), bool(f)))
        return "testpaths", episodes
    if isinstance(obj, list | tuple) and len(obj) == 2:
        s, a = _array(path, "states", obj[0], STATE_WIDTH), _array(path, "actions", obj[1], 2)
        return "manual", [RawEpisode(source, 0, s, a, None)]
    shape = f"a {type(obj).__name__} of {len(obj)} entries" if isinstance(obj, list | tuple) else type(obj).__name__
    raise RecordingError(f"{path}: expected [action_seqs, states, name, success_flags] (testpaths) or "
                         f"[states, actions] (manual path), got {shape}")


def _final_run(xy: np.ndarray) -> int:
    """How many rows at the end repeat the last (x, y)."""
    same = np.all(xy[1:] == xy[:-1], axis=1)
    n = 1
    while n <= len(same) and same[-n]:
        n += 1
    return n


def _failure(raw: RawEpisode) -> tuple[str, str]:
    """How the episode ended (a ``Failure`` value), and whether the file said so (``flag``) or it is inferred."""
    last_loads = np.abs(raw.states[-ROWS_PER_STEP:, [LOAD1, LOAD2]])
    overload = bool((last_loads > MAX_LOAD_UNITS).any())
    if raw.success is not None:
        return ("none" if raw.success else "overload" if overload else "drop"), "flag"
    if overload:
        return "overload", "inferred"
    return ("drop" if _final_run(raw.states[:, :2]) >= DROP_FROZEN_ROWS else "none"), "inferred"


def _block_mean(values: np.ndarray, n_blocks: int) -> np.ndarray:
    """Mean over each block of ``ROWS_PER_STEP`` rows ignoring NaN (NaN where a block has none)."""
    rows = n_blocks * ROWS_PER_STEP
    padded = np.full((rows, *values.shape[1:]), np.nan)
    padded[: len(values)] = values
    blocks = padded.reshape(n_blocks, ROWS_PER_STEP, *values.shape[1:])
    count = np.sum(~np.isnan(blocks), axis=1)
    total = np.nansum(blocks, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def map_episode(raw: RawEpisode, path) -> dict:
    """One recorded episode at our control step: states (K + 1, 4), actions (K, 2), failure, per-step extras."""
    import pandas as pd

    failure, label_source = _failure(raw)
    rows = min(len(raw.states), len(raw.actions))
    if rows < ROWS_PER_STEP + 1:
        raise RecordingError(f"{path}: episode {raw.index}: {rows} rows with an action make fewer than 2 control "
                             f"steps")
    s, a = raw.states[:rows], raw.actions[:rows]
    trimmed = 0
    if failure == "drop":
        trimmed = _final_run(s[:, :2]) - 1
        s, a = s[: rows - trimmed], a[: rows - trimmed]
    n = len(s)
    fresh = np.r_[True, np.any(s[1:, :2] != s[:-1, :2], axis=1)]
    xy = np.where(fresh[:, None], s[:, :2], np.nan)
    loads = s[:, [LOAD1, LOAD2]].copy()
    zero_loads = int(np.sum(loads == 0))
    loads[loads == 0] = np.nan
    markers = s[:, MARKERS].reshape(n, 4, 2).copy()
    lost = np.any(np.abs(markers) > PLACEHOLDER_MARKER_M, axis=2)
    markers[lost] = np.nan
    markers *= 1000.0  # metres -> mm
    angle = np.unwrap(s[:, ANGLE])
    blocks = -(-n // ROWS_PER_STEP)
    pos = _block_mean(xy, blocks)
    missing = np.isnan(pos[:, 0])  # never the first step: row 0 is a reading
    if missing.any():  # linear between readings; a stall at the end keeps the last reading
        known = np.flatnonzero(~missing)
        for c in range(2):
            pos[missing, c] = np.interp(np.flatnonzero(missing), known, pos[known, c])
    load = np.nan_to_num(_block_mean(loads, blocks), nan=0.0)
    if blocks < 2:  # a drop whose frozen tail leaves too little
        raise RecordingError(f"{path}: episode {raw.index}: {n} usable rows make fewer than 2 control steps")
    first = np.arange(blocks) * ROWS_PER_STEP
    states = np.column_stack([pos, load[:, 0] * LOAD_SCALE, -load[:, 1] * LOAD_SCALE])
    actions = a[first[:-1]] * ACTION_SCALE
    in_block = [a[f : f + ROWS_PER_STEP] for f in first]
    steps = pd.DataFrame({
        "step": np.arange(blocks, dtype=np.int32),
        "source": np.full(blocks, raw.source, dtype=np.int32),
        "source_episode": np.full(blocks, raw.index, dtype=np.int32),
        "first_row": first.astype(np.int32),
        "rows": np.array([len(b) for b in in_block], dtype=np.int32),
        "fresh_rows": _block_count(fresh, blocks),
        "interpolated": missing,
        "action_changed": np.array([bool(np.any(b != b[0])) for b in in_block]),
        "angle_rad": _block_mean(angle, blocks),
        **{name: _block_mean(markers.reshape(n, 8)[:, i], blocks) for i, name in enumerate(MARKER_NAMES)},
        "load1_raw": load[:, 0],
        "load2_raw": load[:, 1],
    })
    info = {"source": raw.source, "source_episode": raw.index, "state_rows": int(len(raw.states)),
            "action_rows": int(len(raw.actions)), "success_flag": raw.success, "failure": failure,
            "label_source": label_source, "trimmed_rows": int(trimmed), "steps": int(blocks - 1),
            "repeated_rows": int(np.sum(~fresh)), "interpolated_steps": int(missing.sum()),
            "zero_load_readings": zero_loads, "placeholder_marker_rows": int(np.sum(lost.any(axis=1))),
            "angle_wraps": int(np.sum(np.abs(np.diff(s[:, ANGLE])) > np.pi))}
    return {"states": states, "actions": actions, "failure": failure, "steps": steps, "info": info}


def _block_count(mask: np.ndarray, n_blocks: int) -> np.ndarray:
    padded = np.zeros(n_blocks * ROWS_PER_STEP, dtype=bool)
    padded[: len(mask)] = mask
    return padded.reshape(n_blocks, ROWS_PER_STEP).sum(axis=1).astype(np.int32)


def recorded_arcs(tables: list[pd.DataFrame]) -> pd.DataFrame:
    """Each episode's first segment when it is one-in/one-out from the grasp, in the arcs table's columns."""
    import pandas as pd

    rows = []
    for t in tables:
        u = t[["u_left", "u_right"]].to_numpy()
        if not (u[0, 0] == -u[0, 1] != 0):
            continue
        direction = "left" if u[0, 0] < 0 else "right"
        n = int(np.argmax(np.any(u != u[0], axis=1))) or len(u)
        ends = t["failure"].astype(str).iloc[n - 1] if n == len(u) else "none"
        xs = np.r_[t["x_mm"].to_numpy()[:n], t["next_x_mm"].iloc[n - 1]]
        ys = np.r_[t["y_mm"].to_numpy()[:n], t["next_y_mm"].iloc[n - 1]]
        rows += [(0, direction, k, x, y, ends) for k, (x, y) in enumerate(zip(xs, ys, strict=True))]
    return pd.DataFrame(rows, columns=["preload", "direction", "step", "x_mm", "y_mm", "failure"])


def _source_record(path: Path, kind: str, provenance: dict | None) -> dict:
    prov = provenance or {}
    paths = prov.get("paths") or {}
    repo_path = paths.get(str(path), paths.get(path.name))
    if repo_path is None and prov.get("repository"):
        repo_path = f"{REPO_DIRS[kind]}/{path.name}"
    return {"file": str(path), "name": path.name, "kind": kind, "sha256": sha256_file(path),
            "bytes": path.stat().st_size, "repository": prov.get("repository"), "commit": prov.get("commit"),
            "path": repo_path}


def import_t42(paths, name: str, out_dir: str | Path | None = None, provenance: dict | None = None,
               label_before: int = 2, max_bytes: int = MAX_BYTES) -> dict:
    """Read T42 recordings and write them as an episode store in ``out_dir``; return a summary.

    Every file is read and mapped before anything is written; the store is built in a temporary directory
    beside ``out_dir`` and renamed into place (replacing an earlier import there), so an error leaves nothing
    half-written.

    Args:
        paths: the ``testpaths_*.pkl`` / ``manual_path_*.pkl`` files, in episode order.
        name: the recorded data set's name (letters, digits, ``.``, ``_``, ``-``).
        out_dir: where the store goes (default ``$BENCH_CRITIC_CACHE/recorded/<name>``).
        provenance: optional ``{"repository": ..., "commit": ..., "paths": {file or basename: repo path}}``.
        label_before: the failing transition and this many before it get ``fail_label`` (as ``data``).
        max_bytes: the largest file read.
    """
    import pandas as pd

    from bench_critic.data.episodes import episode_table
    from bench_critic.data.store import episode_stats
    from bench_critic.hand.hand import Failure

    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name or ""):
        raise ValueError(f"name {name!r}: use letters, digits, '.', '_' and '-' (starting with a letter or digit)")
    paths = [Path(p) for p in paths]
    if not paths:
        raise ValueError("no recording files given")
    out = Path(out_dir) if out_dir is not None else DEFAULT_ROOT / name
    sources, raws = [], []
    for i, path in enumerate(paths):
        kind, episodes = read_recording(path, i, max_bytes)
        sources.append(_source_record(path, kind, provenance))
        raws += [(path, r) for r in episodes]
    seen = {}
    for s in sources:
        if s["sha256"] in seen:
            raise ValueError(f"{s['file']}: the same content as {seen[s['sha256']]}")
        seen[s["sha256"]] = s["file"]
    mapped = [map_episode(r, p) for p, r in raws]
    tables = [episode_table(i, m["states"], m["actions"], Failure(m["failure"]), label_before)
              for i, m in enumerate(mapped)]
    steps = pd.concat([m["steps"].assign(episode=np.int32(i)) for i, m in enumerate(mapped)], ignore_index=True)
    steps = steps[["episode", *[c for c in steps.columns if c != "episode"]]]
    table = pd.concat(tables, ignore_index=True)
    key = config_hash({"format": IMPORT_FORMAT, "system": SYSTEM, "name": name, "label_before": label_before,
                       "sources": [s["sha256"] for s in sources]})
    summary = {"name": name, "system": SYSTEM, "key": key, "out_dir": str(out), "episodes": len(tables),
               "transitions": int(len(table)), **episode_stats(table), "sources": sources,
               "per_episode": [m["info"] for m in mapped]}
    _write_store(out, tables, table, steps, summary, label_before)
    return summary


def _write_parquet(path: Path, table: pd.DataFrame, metadata: dict[str, str]) -> None:
    """Write a table as the store writes its own: atomically, with page checksums and the given metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrow = pa.Table.from_pandas(table, preserve_index=False)
    arrow = arrow.replace_schema_metadata({**(arrow.schema.metadata or {}),
                                           **{k.encode(): v.encode() for k, v in metadata.items()}})
    atomic_write(path, lambda p: pq.write_table(arrow, p, write_page_checksum=True))


def _write_store(out: Path, tables, table, steps, summary: dict, label_before: int) -> None:
    if out.exists() and any(out.iterdir()) and not list(out.glob("dataset-*.json")):
        raise ValueError(f"{out}: exists and holds no earlier import; give another --out")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o777 & ~mask)  # mkdtemp makes 0700 directories
        for i, t in enumerate(tables):
            _write_parquet(tmp / f"ep_{i:06d}.parquet", t, {"bench_critic.episode": str(i),
                                                          "bench_critic.rows": str(len(t))})
        _write_parquet(tmp / "arcs.parquet", recorded_arcs(tables), {})
        _write_parquet(tmp / "steps.parquet", steps, {})
        table_path = tmp / f"dataset-{len(tables)}.parquet"
        _write_parquet(table_path, table, {})
        meta = {"key": summary["key"], "format": IMPORT_FORMAT, "system": SYSTEM, "scenario": None,
                "name": summary["name"], "seed": None, "episodes": len(tables), "transitions": int(len(table)),
                "episode_length": summary["episode_length"], "episode_end": summary["episode_end"],
                "sources": summary["sources"], "per_episode": summary["per_episode"],
                "mapping": {"rows_per_step": ROWS_PER_STEP, "action_scale": ACTION_SCALE, "load_scale": LOAD_SCALE,
                            "max_load_units": MAX_LOAD_UNITS, "drop_frozen_rows": DROP_FROZEN_ROWS,
                            "placeholder_marker_m": PLACEHOLDER_MARKER_M, "failure_label_before": label_before},
                "sha256": sha256_file(table_path),
                "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "provenance": code_provenance()}
        atomic_write_json(tmp / f"dataset-{len(tables)}.json", meta)  # last: marks the store complete
        old = None
        if out.exists():
            old = out.with_name(f".{out.name}.{os.getpid()}.old.tmp")
            out.rename(old)
        tmp.rename(out)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def load_recorded(out_dir: str | Path):
    """The ``Dataset`` (``bench_critic/data/store.py``) of an imported store, its checksum and columns verified
    (``ValueError`` saying why not)."""
    from bench_critic.data.store import load_imported

    return load_imported(out_dir)


def add_import_parser(subparsers) -> argparse.ArgumentParser:
    """``bench-critic import t42 PATH... --name NAME [--out DIR]`` on a subparsers object."""
    p = subparsers.add_parser("import", help="turn recorded real-hand data into an episode store")
    systems = p.add_subparsers(dest="system", required=True, help="the recording's format: t42")
    t = systems.add_parser("t42", help="the authors' Model-T42 recordings (testpaths_*.pkl, manual_path_*.pkl)")
    t.add_argument("paths", nargs="+", metavar="PATH", help="recording files (read with a restricted unpickler)")
    t.add_argument("--name", required=True, help="the recorded data set's name (e.g. t42-cyl35)")
    t.add_argument("--out", default=None, help=f"the store's directory (default {DEFAULT_ROOT}/<name>)")
    t.add_argument("--repository", default=None, help="where the files come from (owner/name), for provenance")
    t.add_argument("--commit", default=None, help="the repository's commit the files were read at")
    t.add_argument("--label-before", type=int, default=2,
                   help="label the failing transition and this many before it as failures (default 2)")
    t.set_defaults(func=cmd_import)
    return p


def cmd_import(args: argparse.Namespace) -> int:
    """Run ``import t42`` and print what was written."""
    if args.label_before < 0:
        raise ValueError(f"--label-before must be at least 0, got {args.label_before}")
    prov = {"repository": args.repository, "commit": args.commit} if args.repository else None
    s = import_t42(args.paths, args.name, args.out, provenance=prov, label_before=args.label_before)
    ends = ", ".join(f"{k} {v}" for k, v in sorted(s["episode_end"].items()))
    print(f"imported {len(s['sources'])} file(s): {s['episodes']} episodes, {s['transitions']} transitions "
          f"({ends}) into {s['out_dir']} (key {s['key']})")
    return 0
