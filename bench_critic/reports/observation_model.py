"""The observation-model study's report (``scripts/observation_model.py``): ``README.md`` rebuilt from the study
directory's tables and ``manifest.json`` alone (``bench-critic report results/sim-to-real-observed``).

Tables the script writes: ``parameters.json`` (the camera's and load sensors' figures measured on the real rows,
the calibration and the sized ``hand.observation`` values, the same figures on the observed simulated data),
``instrument.csv`` (system, figure, value, low, high: real, padded, padded + observation) and ``imported_view.csv``
(step figures of our hand read through the real hand's import); settings, data keys and sources in the manifest.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from bench_critic.reports.sim_to_real import instrument_table, protocol_lines
from bench_critic.reports.studies import sources_table, study_header
from bench_critic.tracking.atomic import atomic_write_text, read_json_object


def rebuild(out_dir: str | Path) -> str:
    """Write ``README.md`` in ``out_dir`` from its tables and manifest; return it."""
    out = Path(out_dir)
    manifest = read_json_object(out / "manifest.json", "study manifest")
    params = json.loads((out / "parameters.json").read_text())
    readme = "\n".join(report_lines(manifest, pd.read_csv(out / "instrument.csv"), params,
                                    pd.read_csv(out / "imported_view.csv")))
    atomic_write_text(out / "README.md", readme)
    return readme


def value(inst: pd.DataFrame, system: str, figure: str) -> float:
    """``instrument.csv``'s value of ``figure`` for ``system``."""
    return float(inst.loc[(inst["system"] == system) & (inst["figure"] == figure), "value"].iloc[0])


def report_lines(manifest: dict, inst: pd.DataFrame, params: dict, views: pd.DataFrame) -> list[str]:
    m, v, c, cal = params["measured"], params["values"], params["observed_check"], params["calibration"]
    st = manifest["settings"]
    pixel_bin, neighbour_rows, small_load = st["pixel_bin_mm"], st["neighbour_rows"], st["small_load_units"]
    systems = [s["name"] for s in manifest["systems"]]
    real = [s for s in manifest["systems"] if s["real"]]
    simulated = [s for s in manifest["systems"] if not s["real"]]
    we = m["white_error_mm"]
    rounds = ", ".join(f"{r['noise_mm']} / {r['repeat_probability']}" for r in cal["rounds"])
    fig = lambda s, f: value(inst, s, f)  # noqa: E731
    vw = list(views.itertuples())
    floor = float(np.sqrt(2 * (v["noise_mm"] ** 2 + v["quantisation_mm"] ** 2 / 12)))
    drift = float(np.sqrt(max(fig(systems[2], "open-loop RMSE at 100 steps (mm)") ** 2 - 2 * floor**2, 0.0)))
    view_lines = ["| system (0.4 s steps) | transitions | step median [10th, 90th pct] (mm) | 99th pct (mm) | "
                  "steps without motion (%) | steps > 1 mm (%) | median speed (mm/s) |",
                  "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in views.itertuples():
        view_lines.append(f"| {r.system} | {r.transitions:,} | {r.step_mm_median:.3f} [{r.step_mm_p10:.3f}, "
                          f"{r.step_mm_p90:.3f}] | {r.step_mm_p99:.2f} | {100 * r.still_share:.2f} | "
                          f"{100 * r.large_step_share:.2f} | {r.speed_mm_s_median:.2f} |")
    lines = [
        *study_header(manifest, "The simulated hand with an observation model, beside the real Model-T42"),
        f"Simulated data: `{manifest['scenario']}`, profile `{manifest['profile']}`, root seed {manifest['seed']}, "
        "padded hand; data keys " + ", ".join(f"{s['name']}: `{s['data_key']}`" for s in simulated)
        + f". Real data: the cyl35 import (key `{', '.join(s['data_key'] for s in real)}`, docs/real_t42.md), its "
        "raw 10 Hz rows for the sizing.",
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
        f"{pixel_bin[0]} and {pixel_bin[1]} mm ({m['pixel_mm']:.3f} mm; {100 * m['pixel_band_share']:.0f} % of the "
        f"non-zero changes; their overall median {m['nonzero_dx_median_mm']:.3f} mm): one camera pixel. y changes "
        f"are finer (median {m['nonzero_dy_median_mm']:.2f} mm: the camera's pixel grid is turned against the frame); "
        "the model quantises both "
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
        f"the readings whose neighbours (+-{neighbour_rows} rows) read under {small_load:g} raw units in "
        f"median ({100 * m['small_load_share']:.0f} % of the readings), {100 * m['zero_share_other_load']:.2f} % "
        "of the others |",
        f"| `load_dropout_below_n` | {v['load_dropout_below_n']} | {small_load:g} raw units x 15/280 (the "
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
        *instrument_table(inst, systems),
        "",
        f"Learnability protocol (the scenario's transition model, 128 x 2 MLP, default training, seed "
        f"{manifest['seed']}):",
        protocol_lines(manifest["systems"]),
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
        f"{fig(systems[1], 'step length median (mm)'):.3f} to {fig(systems[2], 'step length median (mm)'):.2f} mm "
        f"(real {fig(systems[0], 'step length median (mm)'):.2f} mm at 0.4 s), "
        f"{fig(systems[2], 'steps without motion (%)'):.1f} % of the steps show no motion (real import "
        f"{fig(systems[0], 'steps without motion (%)'):.1f} %, padded 0 %), "
        f"{fig(systems[2], 'steps > 1 mm (%)'):.1f} % exceed 1 mm (real {fig(systems[0], 'steps > 1 mm (%)'):.1f} %), "
        f"and the median 'speed' reads {fig(systems[2], 'median speed (mm/s)'):.1f} mm/s, noise, not motion.",
        f"- **Learnability.** The ratio of the model's one-step error to no change rises from "
        f"{fig(systems[1], 'learnability ratio model / no change'):.2f} to "
        f"{fig(systems[2], 'learnability ratio model / no change'):.2f} (real "
        f"{fig(systems[0], 'learnability ratio model / no change'):.2f}): one step of ours moves less than the "
        "camera jitters, and nothing predicts the jitter.",
        f"- **Open loop.** At 10 / 40 / 100 steps {fig(systems[1], 'open-loop RMSE at 10 steps (mm)'):.2f} / "
        f"{fig(systems[1], 'open-loop RMSE at 40 steps (mm)'):.2f} / "
        f"{fig(systems[1], 'open-loop RMSE at 100 steps (mm)'):.2f} mm become "
        f"{fig(systems[2], 'open-loop RMSE at 10 steps (mm)'):.2f} / "
        f"{fig(systems[2], 'open-loop RMSE at 40 steps (mm)'):.2f} / "
        f"{fig(systems[2], 'open-loop RMSE at 100 steps (mm)'):.2f} mm (real, at 0.4 s steps, "
        f"{fig(systems[0], 'open-loop RMSE at 10 steps (mm)'):.2f} / "
        f"{fig(systems[0], 'open-loop RMSE at 40 steps (mm)'):.2f} / "
        f"{fig(systems[0], 'open-loop RMSE at 100 steps (mm)'):.2f}). A reading's own position error is "
        f"{floor:.2f} mm (2-D RMS of the noise and the quantisation) and the windows start from one reading and "
        f"end on another; without these two, the 100-step error would be {drift:.2f} mm: the model trained on "
        "observed states drifts a little more than the noiseless one. The per-path figures fall because the noise "
        "lengthens the measured path, not because the model got better.",
        "- **Unchanged:** workspace, loads (the dropouts touch the few readings under "
        f"{v['load_dropout_below_n']:.1f} N), failures and their labels (from the true trajectory).",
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
        f"{fig(systems[2], 'steps without motion (%)'):.0f} % still steps against "
        f"{fig(systems[0], 'steps without motion (%)'):.1f} %, a learnability ratio of "
        f"{fig(systems[2], 'learnability ratio model / no change'):.2f} against "
        f"{fig(systems[0], 'learnability ratio model / no change'):.2f}. The real import's step averages about two "
        "fresh readings over 0.4 s; ours would show one reading every 0.05 s of an object that moves "
        f"{fig(systems[1], 'step length median (mm)'):.2f} mm in that time, less than a reading's error.",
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
        "- The real repeats come in runs and the real noise differs between x and y "
        f"({we[0] / we[1]:.0f}:1); the model draws both independently and isotropically, matching the pooled "
        "figures only.",
        "- The camera's rate against our step is a choice: sized per 10 Hz row and applied per 0.05 s state. A "
        f"camera that delivers the real ~{10 * (1 - m['repeat_share']):.0f} fresh readings per second would repeat "
        "more often at our rate, not less.",
        "- One seed, one profile (quick), one hand (padded); the real and simulated policies differ (test paths "
        "and keyboard sessions against random actions), as in results/sim-to-real.",
        "",
        "## Sources (read, not copied; no raw data are committed here)",
        "",
        "The import's files; the raw rows the sizing read are the same files (their sha256 checked).",
        "",
        *sources_table(manifest["sources"]),
        "",
    ]
    return lines
