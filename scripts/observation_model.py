"""The simulated hand's observation model (issue 24, item 3): sized from the real recordings, then its instrument.

    OMP_NUM_THREADS=1 python scripts/observation_model.py --recorded /tmp/t42store --raw /tmp/t42 \\
        --cache-dir /tmp/h5cache --out results/sim-to-real-observed

measures the camera and the load sensors on the raw 10 Hz rows of the real cyl35 recordings (``--raw``: the
directory holding ``testpaths_cyl35_d_v0.pkl`` and ``manual_path_cyl35_{0..9}.pkl``, read by
``bench_critic.real.t42.read_recording``), sizes ``hand.observation`` (``bench_critic/hand/observation.py``) from
them, collects the padded hand's quick-profile horseshoe data with it on, and writes under ``--out``:
``parameters.json`` (the measurements and the values), ``instrument.csv`` (one row per system and figure: real,
padded, padded + observation; ``bench_critic/real/instrument.py``, the protocol of ``scripts/sim_to_real.py``)
and ``README.md``. No raw data from the authors' files are written.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from sim_to_real import FOLDS, PROFILE, REAL_STEP_S, SCENARIO, SEED, instrument_table, learnability  # noqa: E402

from bench_critic.real.instrument import instrument_rows, matched_area, step_distribution  # noqa: E402
from bench_critic.tracking.atomic import atomic_write, atomic_write_text  # noqa: E402
from bench_critic.tracking.provenance import git_state, host_info  # noqa: E402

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
            "nonzero_dx_median_mm": float(np.median(nz)),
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


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--recorded", type=Path, required=True, help="an import of the real cyl35 files")
    p.add_argument("--raw", type=Path, required=True, help="directory of the raw cyl35 .pkl files")
    p.add_argument("--cache-dir", type=Path, default=Path(".cache/bench-critic"))
    p.add_argument("--out", type=Path, default=Path("results/sim-to-real-observed"))
    args = p.parse_args(argv)

    from bench_critic.hand.observation import ObservationConfig
    from bench_critic.real.t42 import ROWS_PER_STEP, load_recorded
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
    rows = []
    for s, (ds, step_s) in data.items():
        area = None if s == SYSTEMS[0] else matched_area(ds.table, len(real.table), np.random.default_rng(SEED))
        rows += instrument_rows(s, step_s, ds, learn[s], matched.get(s), area)
        rows.append({"system": s, "figure": "zero load readings (%)", "low": np.nan, "high": np.nan,
                     "value": 100 * float(np.mean(ds.table[["load_left_n", "load_right_n"]].to_numpy() == 0))})
    inst = pd.DataFrame(rows)
    # The sensor figures measured on the observed data as on the real rows.
    sim_rows = [np.vstack([g[["x_mm", "y_mm"]].to_numpy(float), g[["next_x_mm", "next_y_mm"]].to_numpy(float)[-1:]])
                for _, g in obs_ds.table.groupby("episode", sort=True)]
    check = {"repeat_share": float(np.concatenate([repeated(xy) for xy in sim_rows]).mean()),
             "white_error_mm": [float(w) for w in white_error_mm([np.pad(xy, ((0, 0), (0, 2))) for xy in sim_rows])],
             "zero_load_share": float(np.mean(obs_ds.table[["load_left_n", "load_right_n"]].to_numpy() == 0))}
    # Our hand through the real hand's whole pipeline: a camera reading every second state (10 Hz), 4 rows a step.
    step_s = data[SYSTEMS[1]][1]
    every = int(round(0.1 / step_s))
    views = {"padded, read at 10 Hz without the camera, imported": None,
             "padded, read at 10 Hz by the camera, imported": ObservationConfig(**values)}
    view_rows = []
    for name, config in views.items():
        view = imported_view(plain_ds.table, config, every, ROWS_PER_STEP)
        d = step_distribution(view, REAL_STEP_S)
        view_rows.append({"system": name, "transitions": len(view), "step_mm_median": d["step_mm_median"],
                          "step_mm_p10": d["step_mm_p10"], "step_mm_p90": d["step_mm_p90"],
                          "step_mm_p99": d["step_mm_p99"], "still_share": d["still_share"],
                          "large_step_share": d["large_step_share"], "speed_mm_s_median": d["speed_mm_s_median"]})
    real_d = step_distribution(real.table, REAL_STEP_S)
    view_rows.insert(0, {"system": SYSTEMS[0], "transitions": len(real.table),
                         **{k: real_d[k] for k in view_rows[0] if k not in ("system", "transitions")}})
    views_table = pd.DataFrame(view_rows)

    args.out.mkdir(parents=True, exist_ok=True)
    params = {"measured": measured, "calibration": calibration, "values": values, "sets": sets,
              "observed_check": check, "data_keys": keys}
    atomic_write_text(args.out / "parameters.json", json.dumps(params, indent=2) + "\n")
    atomic_write(args.out / "instrument.csv", lambda q: inst.to_csv(q, index=False, float_format="%.6g"))
    atomic_write(args.out / "imported_view.csv", lambda q: views_table.to_csv(q, index=False, float_format="%.6g"))
    readme = report(inst, params, learn, matched, real, views_table)
    atomic_write_text(args.out / "README.md", readme)
    print(readme)
    return 0


def value(inst: pd.DataFrame, system: str, figure: str) -> float:
    return float(inst.loc[(inst["system"] == system) & (inst["figure"] == figure), "value"].iloc[0])


def report(inst: pd.DataFrame, params: dict, learn: dict, matched: dict, real, views: pd.DataFrame) -> str:
    g, h = git_state(), host_info()
    m, v, c, cal = params["measured"], params["values"], params["observed_check"], params["calibration"]
    cmd = "OMP_NUM_THREADS=1 python scripts/observation_model.py " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    protocols = "\n".join(f"- {s}: {learn[s]['protocol']}" + (f"; data-matched: {matched[s]['protocol']}"
                                                                 if s in matched else "") for s in SYSTEMS)
    we = m["white_error_mm"]
    rounds = ", ".join(f"{r['noise_mm']} / {r['repeat_probability']}" for r in cal["rounds"])
    fig = lambda s, f: value(inst, s, f)  # noqa: E731
    vw = list(views.itertuples())
    floor = float(np.sqrt(2 * (v["noise_mm"] ** 2 + v["quantisation_mm"] ** 2 / 12)))
    drift = float(np.sqrt(max(fig(SYSTEMS[2], "open-loop RMSE at 100 steps (mm)") ** 2 - 2 * floor**2, 0.0)))
    view_lines = ["| system (0.4 s steps) | transitions | step median [10th, 90th pct] (mm) | 99th pct (mm) | "
                  "steps without motion (%) | steps > 1 mm (%) | median speed (mm/s) |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in views.itertuples():
        view_lines.append(f"| {r.system} | {r.transitions:,} | {r.step_mm_median:.3f} [{r.step_mm_p10:.3f}, "
                          f"{r.step_mm_p90:.3f}] | {r.step_mm_p99:.2f} | {100 * r.still_share:.2f} | "
                          f"{100 * r.large_step_share:.2f} | {r.speed_mm_s_median:.2f} |")
    lines = [
        "# The simulated hand with an observation model, beside the real Model-T42",
        "",
        f"Command (repository root): `{cmd}`  ",
        f"Code: bench-critic at `{g['commit']}`{' (uncommitted changes in the tree)' if g['dirty'] else ''}; "
        f"machine: {h['cpu']}, {h['cores']} cores, {h['os']}.  ",
        f"Simulated data: `{SCENARIO}`, profile `{PROFILE}`, root seed 1, padded hand; data keys "
        + ", ".join(f"{k}: `{x}`" for k, x in params["data_keys"].items())
        + f". Real data: the cyl35 import (key `{real.meta['key']}`, docs/real_t42.md), its raw 10 Hz rows for the "
        "sizing.",
        "",
        "## The model and its values, measured on the real rows",
        "",
        f"`hand.observation` (`bench_critic/hand/observation.py`), off by default. Measured on {m['rows']:,} raw "
        f"10 Hz rows of {m['episodes']} recorded episodes. One call of the model is one camera reading: in the "
        "collected data below every simulated state (0.05 s) is one reading, twice the real recorder's rate.",
        "",
        "| setting | value | how it was measured |",
        "| --- | --- | --- |",
        f"| `quantisation_mm` | {v['quantisation_mm']} | the median of the row-to-row changes of x between "
        f"{PIXEL_BIN[0]} and {PIXEL_BIN[1]} mm ({m['pixel_mm']:.3f} mm; {100 * m['pixel_band_share']:.0f} % of the "
        f"non-zero changes; their overall median {m['nonzero_dx_median_mm']:.3f} mm): one camera pixel. y changes "
        "are finer (median 0.14 mm: the camera's pixel grid is turned against the frame); the model quantises both "
        "axes at one pitch |",
        f"| `noise_mm` | {v['noise_mm']} | the white error of the fresh readings (exact repeats left out) from the "
        f"covariance of successive differences, sqrt(-cov(d_t, d_t+1)): {we[0]:.3f} mm in x, {we[1]:.3f} mm in y, "
        f"{m['white_error_iso_mm']:.3f} mm per axis pooled (the instrument's errors are 2-D norms, so the pooled "
        "variance is what counts). The value is the noise whose quantised readings of the padded hand's true "
        "trajectories, with the repeats below, give that same pooled figure (grid 0.15-0.60 mm in 0.01 mm steps; "
        "noise and repeats sized together in "
        f"{len(cal['rounds'])} rounds, noise / repeats: {rounds}). "
        f"Subtracting the quantisation's q^2 / 12 from the pooled figure would give "
        f"{cal['noise_from_subtraction_mm']:.2f} mm, too little: repeats lengthen the motion between fresh "
        "readings, which the statistic partly reads as negative noise, and a slow object keeps its quantisation "
        "error from one reading to the next |",
        f"| `repeat_probability` | {v['repeat_probability']} | {100 * m['repeat_share']:.1f} % of the rows repeat "
        f"the previous position exactly; on the padded hand the quantised, noisy readings repeat by themselves in "
        f"{100 * cal['natural_repeat_share']:.1f} % of the states, so p + (1 - p) x that = the measured share. The "
        f"real repeats cluster (P(repeat after a repeat) {m['repeat_after_repeat']:.2f}, after a fresh row "
        f"{m['repeat_after_fresh']:.2f}; runs up to {m['repeat_run_max']} rows, the frozen ends of drops included); "
        "the model's are independent |",
        f"| `load_dropout_probability` | {v['load_dropout_probability']} | {100 * m['zero_load_share']:.2f} % of the "
        f"load readings are exactly 0, all of them amid small readings: {100 * m['zero_share_small_load']:.1f} % of "
        f"the readings whose neighbours (+-{NEIGHBOUR_ROWS} rows) read under {SMALL_LOAD_UNITS:g} raw units in "
        f"median ({100 * m['small_load_share']:.0f} % of the readings), {100 * m['zero_share_other_load']:.2f} % "
        "of the others |",
        f"| `load_dropout_below_n` | {v['load_dropout_below_n']} | {SMALL_LOAD_UNITS:g} raw units x 15/280 (the "
        "import's load scale) |",
        "",
        "Sets: " + " ".join(f"`{s}`" for s in params["sets"]) + ".",
        "",
        f"Measured the same way on the observed padded data: {100 * c['repeat_share']:.1f} % of the states repeat "
        f"(real rows {100 * m['repeat_share']:.1f} %); white error {c['white_error_mm'][0]:.3f} / "
        f"{c['white_error_mm'][1]:.3f} mm in x / y (real {we[0]:.3f} / {we[1]:.3f}); zero loads "
        f"{100 * c['zero_load_share']:.2f} % (real rows {100 * m['zero_load_share']:.2f} %: our hand seldom holds "
        "loads that small). Lost markers are not modelled: they are not part of the 4-D state.",
        "",
        "## The instrument",
        "",
        "As in [results/sim-to-real](../sim-to-real/README.md) (same functions, same protocol); real: the import, "
        "one 0.4 s step = the mean of a step's fresh readings of 4 rows; simulated: 0.05 s steps, each state one "
        "observed reading; the learned model trains on and is scored against the observed states.",
        "",
        *instrument_table(inst, list(SYSTEMS)),
        "",
        "Learnability protocol (the scenario's transition model, 128 x 2 MLP, default training, seed 1):",
        protocols,
        "",
        "## Our hand through the real hand's pipeline",
        "",
        "The padded hand's true trajectories (the same 128 episodes) read every second state (10 Hz, the "
        "recorder's rows), without and with the camera model, then imported as the real recordings are (4 rows a "
        "0.4 s step, the mean of the fresh readings, loads the mean of the non-zero ones): step figures only (at "
        "0.4 s few episodes hold the 100-step windows the open-loop figures need).",
        "",
        *view_lines,
        "",
        "## What the observation model changed",
        "",
        f"- **Steps.** At our 0.05 s step the camera dominates the motion: the median step grows from "
        f"{fig(SYSTEMS[1], 'step length median (mm)'):.3f} to {fig(SYSTEMS[2], 'step length median (mm)'):.2f} mm "
        f"(real {fig(SYSTEMS[0], 'step length median (mm)'):.2f} mm at 0.4 s), "
        f"{fig(SYSTEMS[2], 'steps without motion (%)'):.1f} % of the steps show no motion (real import "
        f"{fig(SYSTEMS[0], 'steps without motion (%)'):.1f} %, padded 0 %), "
        f"{fig(SYSTEMS[2], 'steps > 1 mm (%)'):.1f} % exceed 1 mm (real {fig(SYSTEMS[0], 'steps > 1 mm (%)'):.1f} %), "
        f"and the median 'speed' reads {fig(SYSTEMS[2], 'median speed (mm/s)'):.1f} mm/s, noise, not motion.",
        f"- **Learnability.** The ratio of the model's one-step error to no change rises from "
        f"{fig(SYSTEMS[1], 'learnability ratio model / no change'):.2f} to "
        f"{fig(SYSTEMS[2], 'learnability ratio model / no change'):.2f} (real "
        f"{fig(SYSTEMS[0], 'learnability ratio model / no change'):.2f}): one step of ours moves less than the "
        "camera jitters, and nothing predicts the jitter.",
        f"- **Open loop.** At 10 / 40 / 100 steps {fig(SYSTEMS[1], 'open-loop RMSE at 10 steps (mm)'):.2f} / "
        f"{fig(SYSTEMS[1], 'open-loop RMSE at 40 steps (mm)'):.2f} / "
        f"{fig(SYSTEMS[1], 'open-loop RMSE at 100 steps (mm)'):.2f} mm become "
        f"{fig(SYSTEMS[2], 'open-loop RMSE at 10 steps (mm)'):.2f} / "
        f"{fig(SYSTEMS[2], 'open-loop RMSE at 40 steps (mm)'):.2f} / "
        f"{fig(SYSTEMS[2], 'open-loop RMSE at 100 steps (mm)'):.2f} mm (real, at 0.4 s steps, "
        f"{fig(SYSTEMS[0], 'open-loop RMSE at 10 steps (mm)'):.2f} / "
        f"{fig(SYSTEMS[0], 'open-loop RMSE at 40 steps (mm)'):.2f} / "
        f"{fig(SYSTEMS[0], 'open-loop RMSE at 100 steps (mm)'):.2f}). A reading's own position error is "
        f"{floor:.2f} mm (2-D RMS of the noise and the quantisation) and the windows start from one reading and "
        f"end on another; without these two, the 100-step error would be {drift:.2f} mm: the model trained on "
        "observed states drifts a little more than the noiseless one. The per-path figures fall because the noise "
        "lengthens the measured path, not because the model got better.",
        "- **Unchanged:** workspace, loads (the dropouts touch the few readings under 1.6 N), failures and their "
        "labels (from the true trajectory).",
        f"- **Through the real pipeline** (the table above) the camera changes our hand's steps little: median "
        f"{vw[1].step_mm_median:.2f} -> {vw[2].step_mm_median:.2f} mm, still steps {100 * vw[1].still_share:.1f} -> "
        f"{100 * vw[2].still_share:.1f} % (real {100 * vw[0].still_share:.1f} %). At 0.4 s our object covers "
        f"{vw[1].step_mm_median:.1f} mm, several times a reading's error; the real one "
        f"{vw[0].step_mm_median:.2f} mm. What separates our steps from the real ones is speed "
        f"({vw[1].speed_mm_s_median:.1f} against {vw[0].speed_mm_s_median:.2f} mm/s), not the missing camera.",
        "",
        "## Should it be on by default? No",
        "",
        f"- At our 0.05 s step the sized camera overshoots the real data rather than approaching them: "
        f"{fig(SYSTEMS[2], 'steps without motion (%)'):.0f} % still steps against "
        f"{fig(SYSTEMS[0], 'steps without motion (%)'):.1f} %, a learnability ratio of "
        f"{fig(SYSTEMS[2], 'learnability ratio model / no change'):.2f} against "
        f"{fig(SYSTEMS[0], 'learnability ratio model / no change'):.2f}. The real import's step averages about two "
        "fresh readings over 0.4 s; ours would show one reading every 0.05 s of an object that moves "
        f"{fig(SYSTEMS[1], 'step length median (mm)'):.2f} mm in that time, less than a reading's error.",
        "- What it adds at our step is an error floor that nothing can learn, not dynamics: the model-error "
        "signal the critics are trained on and ranked by would become mostly camera noise, in every simulated "
        "study alike. Read through the real pipeline it changes our hand's figures little (the table above).",
        "- The open-loop errors per step come closer to the real ones with the camera on, but at an 8 times "
        "shorter step, so not at equal time; per mm of path they fall below the real ones, only because the noise "
        "lengthens the measured path.",
        "- Cost of turning it on: every simulated scenario's data key, hence every committed result built on "
        "simulated data, would change and need rebuilding (results/collect, the studies, the planning runs, "
        "results/sim-to-real's simulated columns, docs/hand.md's instrument table, the README's claim table); the "
        "real-recording results (`data.recorded`) would not.",
        "",
        "## What the numbers do not show",
        "",
        "- The real repeats come in runs and the real noise differs between x and y (2:1); the model draws both "
        "independently and isotropically, matching the pooled figures only.",
        "- The camera's rate against our step is a choice: sized per 10 Hz row and applied per 0.05 s state. A "
        "camera that delivers the real ~5 fresh readings per second would repeat more often at our rate, not less.",
        "- One seed, one profile (quick), one hand (padded); the real and simulated policies differ (test paths "
        "and keyboard sessions against random actions), as in results/sim-to-real.",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
