"""An optional, seeded observation model of the simulated hand: what a camera and the load sensors would report.

The real Model-T42's positions are camera readings and its loads servo readings (docs/real_t42.md): positions
jump in pixels of ~0.42 mm, jitter by a few tenths of a millimetre, and about half the 10 Hz rows repeat the
previous frame; loads near zero read an exact 0 now and then. ``observe`` turns the hand's true state
trajectory into such an observed one. Off by default (every setting 0), and then nothing changes: the hand,
its data and its results are those of the noiseless simulator. Its values, measured on the real recordings:
``scripts/observation_model.py`` and ``results/sim-to-real-observed/``.

One call is one camera reading per state: the model knows nothing of time, so sized per 10 Hz recorder row it
describes a reading of the real camera, not one at our 0.05 s control step (see the results' README).
"""

from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field

from bench_critic.config_base import PositiveFloat, Strict

NonNegativeFloat = Annotated[float, Field(ge=0)]
Probability = Annotated[float, Field(ge=0, le=1)]
POSITION = slice(0, 2)  # x_mm, y_mm of the spec's state (bench_critic/hand/spec.py)
LOADS = slice(2, 4)  # load_left_n, load_right_n


class ObservationConfig(Strict):
    """How the hand's state is observed (``hand.observation`` of a scenario; every default is off).

    Applied in this order to each state of a trajectory:

    - ``noise_mm``: standard deviation of a white Gaussian error added to x and y (the camera's jitter);
    - ``quantisation_mm``: x and y rounded to a grid of this pitch, anchored at 0 (a camera pixel);
    - ``repeat_probability``: chance that a state shows the previous *observed* position again (a repeated
      camera frame; repeats chain into runs). The first state of a trajectory is always a fresh reading;
    - ``load_dropout_probability``: chance that a load reads exactly 0, each load on its own; with
      ``load_dropout_below_n`` only where the true load is below that many newtons (on the real hand the
      zeros appear only amid small readings).
    """

    quantisation_mm: NonNegativeFloat = 0.0
    noise_mm: NonNegativeFloat = 0.0
    repeat_probability: Probability = 0.0
    load_dropout_probability: Probability = 0.0
    load_dropout_below_n: PositiveFloat | None = None

    @property
    def enabled(self) -> bool:
        """Whether it changes anything (False: the observation is the true state, bit for bit)."""
        return bool(self.quantisation_mm or self.noise_mm or self.repeat_probability
                    or self.load_dropout_probability)


def observe(states: np.ndarray, config: ObservationConfig | None, rng: np.random.Generator,
            continues: np.ndarray | None = None) -> np.ndarray:
    """The observed trajectory of the true ``states`` (T + 1, 4): x, y (mm), then the two loads (N).

    Returns a new array; with ``config`` None or off, a copy of ``states`` (and ``rng`` is not drawn from).
    Failure labels are not the observation's business: they follow the true trajectory (the hand decides them).
    ``continues``: the observed state that ``states[0]`` was already read as (a trajectory that goes on after a
    pause, e.g. a replan): that reading stays row 0, and a repeated frame at row 1 shows it again; the draws are
    the same either way.

    Raises:
        ValueError: ``states`` is not a finite (T + 1, 4) array.
    """
    s = np.asarray(states, dtype=float)
    if s.ndim != 2 or s.shape[1] != 4 or len(s) == 0 or not np.isfinite(s).all():
        raise ValueError(f"observe: expected a finite (T + 1, 4) state trajectory, got shape {s.shape}")
    out = s.copy()
    if config is None or not config.enabled:
        return out
    n = len(s)
    # Every draw is made whatever the settings, so that one setting's change leaves the others' draws alone.
    noise = rng.standard_normal((n, 2))
    repeat = rng.random(n) < config.repeat_probability
    dropout = rng.random((n, 2)) < config.load_dropout_probability
    xy = out[:, POSITION] + config.noise_mm * noise
    if config.quantisation_mm > 0:
        xy = config.quantisation_mm * np.round(xy / config.quantisation_mm)
    repeat[0] = False
    if continues is not None:  # row 0 is the reading already made, not a fresh one
        xy[0] = np.asarray(continues, dtype=float)[POSITION]
    last_fresh = np.maximum.accumulate(np.where(repeat, 0, np.arange(n)))
    out[:, POSITION] = xy[last_fresh]
    if config.load_dropout_below_n is not None:
        dropout &= s[:, LOADS] < config.load_dropout_below_n
    out[:, LOADS] = np.where(dropout, 0.0, out[:, LOADS])
    if continues is not None:
        out[0, LOADS] = np.asarray(continues, dtype=float)[LOADS]
    return out
