"""The simulated hand's observation model (issue 24, item 3): sized from the real recordings, then its instrument.

    OMP_NUM_THREADS=1 python scripts/observation_model.py --recorded /tmp/t42store --raw /tmp/t42 \\
        --cache-dir /tmp/h5cache --out results/sim-to-real-observed

measures the camera and the load sensors on the raw 10 Hz rows of the real cyl35 recordings (``--raw``: the
directory holding ``testpaths_cyl35_d_v0.pkl`` and ``manual_path_cyl35_{0..9}.pkl``, the files the import read,
read by ``bench_critic.real.t42.read_recording``), sizes ``hand.observation`` (``bench_critic/hand/observation.py``)
from them, collects the padded hand's quick-profile horseshoe data with it on, and writes under ``--out`` the
study's tables: ``parameters.json`` (the measurements and the values), ``instrument.csv`` (one row per system and
figure: real, padded, padded + observation; ``bench_critic/real/instrument.py``, the protocol of
``scripts/sim_to_real.py``) and ``imported_view.csv``; then ``manifest.json`` (settings, data keys, sources; last:
the study is complete) and ``README.md``, which ``bench-critic report results/sim-to-real-observed`` rebuilds from
those files alone (``bench_critic/reports/observation_model.py``). No raw data from the authors' files are written.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.real.instrument import (
    FOLDS,
    REAL_STEP_S,
    SEED,
    SIM_PROFILE,
    SIM_SCENARIO,
    WINDOWS,
    instrument_rows,
    learnability,
    matched_area,
    step_distribution,
)
from bench_critic.reports.observation_model import rebuild
from bench_critic.reports.studies import write_study_manifest
from bench_critic.tracking.atomic import atomic_write, atomic_write_text

SCENARIO, PROFILE = SIM_SCENARIO, SIM_PROFILE
RAW_FILES = ("testpaths_cyl35_d_v0.pkl", *(f"manual_path_cyl35_{i}.pkl" for i in range(10)))
PIXEL_BIN = (0.35, 0.50)  # the band around one camera pixel (~0.42 mm) that a row-to-row change in x falls in
NEIGHBOUR_ROWS = 5  # a load reading's neighbours: the readings up to 5 rows (0.5 s) either side
SMALL_LOAD_UNITS = 30.0  # below it (raw servo units) the real zeros appear; none above (measured)
LOAD_SCALE = 15.0 / 280.0  # docs/real_t42.md: raw servo units -> the import's "newtons"
SYSTEMS = ("real T42 cyl35", f"padded (sim, {PROFILE})", f"padded + observation (sim, {PROFILE})")


def raw_rows(raw_dir: Path) -> list[np.ndarray]:
    """The (M, 13) state rows of each recorded episode, as the files hold them (10 Hz)."""
    from bench_critic.real.t42 import read_recording

    out = []
    for i, name in enumerate(RAW_FILES):
        _, episodes = read_recording(raw_dir / name, i)
        out += [e.states for e in episodes]
    return out


def repeated(xy: np.ndarray) -> np.ndarray:
    """(M - 1,) whether row t + 1 shows exactly row t's position."""
    return np.all(xy[1:] == xy[:-1], axis=1)


def white_error_mm(episodes: list[np.ndarray]) -> np.ndarray:
    """Per axis, the standard deviation of a white error on the fresh readings: for readings p_t = s_t + e_t of a
    smooth motion s, successive differences share -Var(e) (cov(d_t, d_t+1) = -Var(e) + a small motion term), so
    sqrt(-cov) estimates the error (quantisation included) without fitting the motion."""
    pairs = []
    for s in episodes:
        xy = s[np.r_[True, ~repeated(s[:, :2])], :2]
        d = np.diff(xy, axis=0)
        pairs.append(np.stack([d[:-1], d[1:]], axis=1))
    p = np.concatenate(pairs)
    cov = np.mean((p[:, 0] - p[:, 0].mean(axis=0)) * (p[:, 1] - p[:, 1].mean(axis=0)), axis=0)
    return np.sqrt(np.maximum(-cov, 0.0))


def measure(episodes: list[np.ndarray]) -> dict:
    """The camera's and the load sensors' figures on the raw rows (see the README for each rule)."""
    dx = np.concatenate([np.diff(s[:, 0]) for s in episodes])
    dy = np.concatenate([np.diff(s[:, 1]) for s in episodes])
    nz = np.abs(dx[dx != 0])
    band = nz[(nz >= PIXEL_BIN[0]) & (nz <= PIXEL_BIN[1])]
    rep = np.concatenate([repeated(s[:, :2]) for s in episodes])
    prev = np.concatenate([repeated(s[:, :2])[:-1] for s in episodes])
    nxt = np.concatenate([repeated(s[:, :2])[1:] for s in episodes])
    runs = []
    for s in episodes:
        edges = np.flatnonzero(np.diff(np.r_[0, repeated(s[:, :2]).astype(int), 0]))
        runs += list(edges[1::2] - edges[::2])
    zeros, small = [], []
    for s in episodes:
        for col in (11, 12):
            v = s[:, col]
            near = np.array([np.median(np.abs(w[w != 0])) if np.any(w != 0) else 0.0
                             for w in (v[max(0, i - NEIGHBOUR_ROWS): i + NEIGHBOUR_ROWS + 1] for i in range(len(v)))])
            zeros.append(v == 0)
            small.append(near < SMALL_LOAD_UNITS)
    zeros, small = np.concatenate(zeros), np.concatenate(small)
    white = white_error_mm(episodes)
    return {"rows": int(sum(len(s) for s in episodes)), "episodes": len(episodes),
            "pixel_mm": float(np.median(band)), "pixel_band_share": float(len(band) / len(nz)),
            "nonzero_dx_median_mm": float(np.median(nz)), "nonzero_dy_median_mm": float(np.median(np.abs(dy[dy != 0]))),
            "white_error_mm": [float(w) for w in white],
            "white_error_iso_mm": float(np.sqrt(np.mean(white**2))),
            "repeat_share": float(rep.mean()), "repeat_after_repeat": float(nxt[prev].mean()),
            "repeat_after_fresh": float(nxt[~prev].mean()), "repeat_run_max": int(max(runs)),
            "zero_load_share": float(zeros.mean()), "zero_share_small_load": float(zeros[small].mean()),
            "zero_share_other_load": float(zeros[~small].mean()), "small_load_share": float(small.mean())}


def observed_readings(table: pd.DataFrame, config, rows_every: int = 1) -> list[np.ndarray]:
    """Per episode, ``observe`` of the true states of a simulated ``table`` (every ``rows_every``-th state; seeded
    by the episode) as (T + 1, 4) arrays."""
    from bench_critic.hand.observation import observe

    cols = ["x_mm", "y_mm", "load_left_n", "load_right_n"]
    out = []
    for ep, g in table.groupby("episode", sort=True):
        states = np.vstack([g[cols].to_numpy(float), g[[f"next_{c}" for c in cols]].to_numpy(float)[-1:]])
        out.append(observe(states[::rows_every], config, np.random.default_rng([SEED, int(ep)])))
    return out


def size(m: dict, sim_table: pd.DataFrame) -> tuple[dict, dict]:
    """The ``hand.observation`` values from the measurements, each matched on the padded hand's true trajectories
    by the statistic that measured it on the real rows (and what the calibration found)."""
    from bench_critic.hand.observation import ObservationConfig

    q = round(m["pixel_mm"], 2)
    # The noise and the repeats are sized together: the white-error figure of the fresh readings depends on both
    # (repeats lengthen the motion between fresh readings, which the statistic partly takes for -noise), and the
    # repeat share on the noise (quantised noisy readings of a slow object repeat by themselves). Each round picks
    # the noise whose readings of the padded hand give the real figure under the current repeats, then the repeats
    # that make the real share: p + (1 - p) x the share that repeats by themselves.
    grid = np.round(np.arange(0.15, 0.61, 0.01), 2)
    repeat, rounds = 0.0, []
    for _ in range(3):
        pooled = [float(np.sqrt(np.mean(white_error_mm(observed_readings(sim_table, ObservationConfig(
            quantisation_mm=q, noise_mm=float(n), repeat_probability=repeat))) ** 2))) for n in grid]
        noise = float(grid[int(np.argmin(np.abs(np.array(pooled) - m["white_error_iso_mm"])))])
        natural = float(np.mean(np.concatenate([repeated(o[:, :2]) for o in observed_readings(
            sim_table, ObservationConfig(quantisation_mm=q, noise_mm=noise))])))
        repeat = round(max(m["repeat_share"] - natural, 0.0) / (1 - natural), 2)
        rounds.append({"noise_mm": noise, "natural_repeat_share": natural, "repeat_probability": repeat,
                       "pooled_white_error_mm": pooled})
    values = {"quantisation_mm": q, "noise_mm": noise, "repeat_probability": repeat,
              "load_dropout_probability": round(m["zero_share_small_load"], 3),
              "load_dropout_below_n": round(SMALL_LOAD_UNITS * LOAD_SCALE, 2)}
    return values, {"natural_repeat_share": natural, "noise_grid_mm": grid.tolist(), "rounds": rounds,
                    "noise_from_subtraction_mm": float(np.sqrt(max(m["white_error_iso_mm"] ** 2 - q**2 / 12, 0)))}


def imported_view(table: pd.DataFrame, config, rows_every: int, rows_per_step: int) -> pd.DataFrame:
    """The simulated episodes as the real hand's import sees them: the true states read by the camera at every
    ``rows_every``-th state (a 10 Hz recorder row), then ``rows_per_step`` rows make one step whose position is the
    mean of its fresh readings and whose loads the mean of the non-zero ones (``bench_critic/real/t42.py``'s
    rule). Only what the step figures need: positions, loads and the failure of each transition."""
    from bench_critic.real.t42 import ROWS_PER_STEP, _block_mean

    assert rows_per_step == ROWS_PER_STEP
    ends = table.groupby("episode", sort=True)["failure"].last().astype(str)
    frames = []
    for (ep, end), rows in zip(ends.items(), observed_readings(table, config, rows_every), strict=True):
        n_blocks = -(-len(rows) // rows_per_step)
        if n_blocks < 2:
            continue
        fresh = np.r_[True, ~repeated(rows[:, :2])]
        pos = _block_mean(np.where(fresh[:, None], rows[:, :2], np.nan), n_blocks)
        missing = np.isnan(pos[:, 0])
        known = np.flatnonzero(~missing)
        for c in range(2):
            pos[missing, c] = np.interp(np.flatnonzero(missing), known, pos[known, c])
        loads = np.nan_to_num(_block_mean(np.where(rows[:, 2:] == 0, np.nan, rows[:, 2:]), n_blocks))
        st = np.column_stack([pos, loads])
        f = np.full(n_blocks - 1, "none", dtype=object)
        f[-1] = end
        frame = pd.DataFrame(st[:-1], columns=["x_mm", "y_mm", "load_left_n", "load_right_n"])
        frame[["next_x_mm", "next_y_mm", "next_load_left_n", "next_load_right_n"]] = st[1:]
        frame["episode"], frame["failure"] = int(ep), f
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def collect(scenario, cache_dir: Path):
    from bench_critic.data.store import Collector
    from bench_critic.executors import LocalExecutor

    pool = LocalExecutor(1)
    try:
        collector = Collector(scenario, cache_dir, pool)
        return collector.collect(), collector.key
    finally:
        pool.close()


def instrument_frame(data: dict, learn: dict, matched: dict, real_states: int) -> pd.DataFrame:
    """``instrument.csv``: ``instrument_rows`` of each system (``data``: name -> (Dataset, control step), the real
    one first; the simulated ones' visited area at ``real_states`` states) and its share of zero load readings."""
    rows = []
    for i, (s, (ds, step_s)) in enumerate(data.items()):
        area = None if i == 0 else matched_area(ds.table, real_states, np.random.default_rng(SEED))
        rows += instrument_rows(s, step_s, ds, learn[s], matched.get(s), area)
        rows.append({"system": s, "figure": "zero load readings (%)", "low": np.nan, "high": np.nan,
                     "value": 100 * float(np.mean(ds.table[["load_left_n", "load_right_n"]].to_numpy() == 0))})
    return pd.DataFrame(rows)


def observed_check(table: pd.DataFrame) -> dict:
    """The sensor figures measured on observed simulated data (``table``) as ``measure`` does on the real rows."""
    sim_rows = [np.vstack([g[["x_mm", "y_mm"]].to_numpy(float), g[["next_x_mm", "next_y_mm"]].to_numpy(float)[-1:]])
                for _, g in table.groupby("episode", sort=True)]
    return {"repeat_share": float(np.concatenate([repeated(xy) for xy in sim_rows]).mean()),
            "white_error_mm": [float(w) for w in white_error_mm([np.pad(xy, ((0, 0), (0, 2))) for xy in sim_rows])],
            "zero_load_share": float(np.mean(table[["load_left_n", "load_right_n"]].to_numpy() == 0))}


def pipeline_views(real_table: pd.DataFrame, plain_table: pd.DataFrame, values: dict, step_s: float) -> pd.DataFrame:
    """``imported_view.csv``: the step figures of the real import and of our hand's true trajectories
    (``plain_table``, ``step_s`` apart) read by a 10 Hz recorder without and with the camera (``values``), each
    imported as the real recordings are (4 rows a 0.4 s step)."""
    from bench_critic.hand.observation import ObservationConfig
    from bench_critic.real.t42 import ROWS_PER_STEP

    every = int(round(0.1 / step_s))
    views = {"padded, read at 10 Hz without the camera, imported": None,
             "padded, read at 10 Hz by the camera, imported": ObservationConfig(**values)}
    keys = ("step_mm_median", "step_mm_p10", "step_mm_p90", "step_mm_p99", "still_share", "large_step_share",
            "speed_mm_s_median")
    rows = [{"system": SYSTEMS[0], "transitions": len(real_table),
             **{k: step_distribution(real_table, REAL_STEP_S)[k] for k in keys}}]
    for name, config in views.items():
        view = imported_view(plain_table, config, every, ROWS_PER_STEP)
        d = step_distribution(view, REAL_STEP_S)
        rows.append({"system": name, "transitions": len(view), **{k: d[k] for k in keys}})
    return pd.DataFrame(rows)


def study_systems(data: dict, keys: dict, learn: dict, matched: dict) -> list[dict]:
    """The manifest's ``systems``: per column of ``instrument.csv`` its name, control step, data key and
    learnability protocols (the first system is the real one)."""
    return [{"name": s, "real": i == 0, "control_step_s": float(step_s), "data_key": keys[s],
             "learnability_protocol": learn[s]["protocol"],
             "matched_protocol": matched[s]["protocol"] if s in matched else None}
            for i, (s, (_, step_s)) in enumerate(data.items())]


def raw_sources(raw_dir: Path, imported: list[dict]) -> list[dict]:
    """The import's source records (repository, path, commit, sha256, bytes) of the ``RAW_FILES`` in ``raw_dir``,
    after checking that each raw file is the very file the import read (its sha256)."""
    by_name = {Path(s["path"]).name: s for s in imported}
    out = []
    for name in sorted(RAW_FILES, key=lambda n: by_name[n]["path"] if n in by_name else n):
        sha = hashlib.sha256((raw_dir / name).read_bytes()).hexdigest()
        if name not in by_name or by_name[name]["sha256"] != sha:
            raise SystemExit(f"{raw_dir / name}: not a file the import read (--recorded: "
                             f"{by_name[name]['sha256'] if name in by_name else 'no such source'}; this file {sha})")
        out.append({k: by_name[name].get(k) for k in ("repository", "path", "commit", "sha256", "bytes")})
    return out


def write_study(out: Path, command: str, started: float | None, *, params: dict, inst: pd.DataFrame,
                views: pd.DataFrame, systems: list[dict], sources: list[dict]) -> str:
    """Write the study's tables, then its manifest (last: the study is complete), then the report
    (``bench_critic.reports.observation_model.rebuild``); return the README.

    ``systems``: one record per column of ``inst`` (name, real, control_step_s, data_key, learnability_protocol,
    matched_protocol), the real system first; ``sources``: the files read in place."""
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out / "parameters.json", json.dumps(params, indent=2) + "\n")
    # 10 significant digits: no value the README rounds lands on the other side of a rounding edge.
    atomic_write(out / "instrument.csv", lambda q: inst.to_csv(q, index=False, float_format="%.10g"))
    atomic_write(out / "imported_view.csv", lambda q: views.to_csv(q, index=False, float_format="%.10g"))
    write_study_manifest(out, "observation_model", command, sources, started, scenario=SCENARIO, profile=PROFILE,
                         seed=SEED, folds=FOLDS, windows=WINDOWS, systems=systems,
                         settings={"pixel_bin_mm": list(PIXEL_BIN), "neighbour_rows": NEIGHBOUR_ROWS,
                                   "small_load_units": SMALL_LOAD_UNITS, "load_scale": LOAD_SCALE,
                                   "raw_files": list(RAW_FILES)})
    return rebuild(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--recorded", type=Path, required=True, help="an import of the real cyl35 files")
    p.add_argument("--raw", type=Path, required=True, help="directory of the raw cyl35 .pkl files")
    p.add_argument("--cache-dir", type=Path, default=Path(".cache/bench-critic"))
    p.add_argument("--out", type=Path, default=Path("results/sim-to-real-observed"))
    args = p.parse_args(argv)
    started = time.time()
    command = "OMP_NUM_THREADS=1 python scripts/observation_model.py " + " ".join(
        shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))

    from bench_critic.real.t42 import load_recorded
    from bench_critic.scenario import load_scenario

    real = load_recorded(args.recorded)
    measured = measure(raw_rows(args.raw))
    plain = load_scenario(SCENARIO, PROFILE, hand="padded")
    plain_ds, plain_key = collect(plain, args.cache_dir)
    values, calibration = size(measured, plain_ds.table)
    sets = [f"hand.observation.{k}={v}" for k, v in values.items()]
    observed = load_scenario(SCENARIO, PROFILE, hand="padded", sets=sets)
    obs_ds, obs_key = collect(observed, args.cache_dir)

    base = load_scenario(SCENARIO, PROFILE)
    train_size = int(round(len(real.table) * (FOLDS - 1) / FOLDS))
    learn = {SYSTEMS[0]: learnability(real, real.meta["key"], base, args.cache_dir, real=True)}
    data = {SYSTEMS[0]: (real, REAL_STEP_S)}
    keys, matched = {}, {}
    for name, sc, ds, key in ((SYSTEMS[1], plain, plain_ds, plain_key), (SYSTEMS[2], observed, obs_ds, obs_key)):
        data[name], keys[name] = (ds, sc.hand.control.time_step_s * sc.hand.control.substeps), key
        learn[name] = learnability(ds, key, sc, args.cache_dir, real=False)
        matched[name] = learnability(ds, key, sc, args.cache_dir, real=False, matched_transitions=train_size)
    views = pipeline_views(real.table, plain_ds.table, values, data[SYSTEMS[1]][1])
    params = {"measured": measured, "calibration": calibration, "values": values, "sets": sets,
              "observed_check": observed_check(obs_ds.table)}
    readme = write_study(args.out, command, started, params=params,
                         inst=instrument_frame(data, learn, matched, len(real.table)), views=views,
                         systems=study_systems(data, {SYSTEMS[0]: real.meta["key"], **keys}, learn, matched),
                         sources=raw_sources(args.raw, real.meta["sources"]))
    print(readme)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
