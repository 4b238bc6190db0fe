"""The ``hand`` section of a scenario: physical parameters, variation, control, grasp and failure rules."""

from __future__ import annotations

from pydantic import BaseModel, field_validator, model_serializer, model_validator

from bench_critic.config_base import Fraction, PositiveFloat, PositiveInt, Strict, deep_merge
from bench_critic.hand.observation import ObservationConfig
from bench_critic.hand.params import HandParams, RelativeRanges
from bench_critic.hand.spec import DEFAULT_HAND, HANDS, HandModel, SystemSpec, get_hand


class VariationConfig(Strict):
    """Seeded variation of the "real system".

    ``hand`` is drawn once per hand (manufacturing differences between units of one design); ``rollout``
    is drawn again at every ``reset`` (wear, temperature, re-placing the object); ``action_noise`` is the
    relative standard deviation of each actuator's per-step motion (backlash, servo error). The defaults
    make repeated rollouts of one action sequence differ by about a millimetre after a few hundred steps.
    """

    enabled: bool = True
    hand: RelativeRanges = RelativeRanges(friction=0.10, masses=0.10, springs=0.10, damping=0.10,
                                          tendon_stiffness=0.10)
    # Measured (tests/test_hand.py): these give a median spread of ~0.5 mm after 200 steps and ~1 mm
    # after 300 steps between rollouts of one random action sequence.
    rollout: RelativeRanges = RelativeRanges(friction=0.05, masses=0.0, springs=0.05, damping=0.0,
                                             tendon_stiffness=0.05)
    action_noise: Fraction = 0.2


class ControlConfig(Strict):
    """Simulation and actuation timing.

    1 ms steps with 50 solver iterations keep the left/right symmetry of the arcs (the prototype found
    1/240 s breaks it); 50 substeps make one control period 0.05 s (20 Hz); a unit action moves an
    actuator by 0.01 rad, which moves the object ~0.1 mm per step, as the Gazebo hand did.
    """

    time_step_s: PositiveFloat = 1e-3
    substeps: PositiveInt = 50
    solver_iterations: PositiveInt = 50
    unit_angle_rad: PositiveFloat = 0.01
    load_average_substeps: PositiveInt = 10

    @model_validator(mode="after")
    def _average_within_period(self) -> ControlConfig:
        if self.load_average_substeps > self.substeps:
            raise ValueError(
                f"load_average_substeps ({self.load_average_substeps}) must be at most substeps ({self.substeps})"
            )
        return self


class GraspConfig(Strict):
    """How ``reset`` forms the grasp: hold the object, close until the grasp load, settle, release, settle.

    6 N (about 5 N once released) leaves room both ways for random actions: ~1.5 N below it the object
    falls, 15 N is the overload.
    """

    # Between the fingertips of the T42-scale fingers, touching the palm pad's resting face.
    object_start_mm: tuple[float, float] = (0.0, -100.0)
    grasp_load_n: PositiveFloat = 6.0
    close_rate_rad_per_s: PositiveFloat = 1.0
    hold_settle_s: PositiveFloat = 0.1
    release_settle_s: PositiveFloat = 0.4
    max_close_s: PositiveFloat = 5.0


class FailureConfig(Strict):
    """When a transition fails (prototype thresholds, scaled from the Gazebo model's rules).

    A drop is a fall of more than ``slip_mm_per_step`` in one control step (free fall covers 12 mm in
    0.05 s; a 3 mm rule also flagged slips that the fingertips re-catch, which are ordinary, if hard to
    predict, transitions), the object's centre below both fingertips, or a finger out of contact for
    ``contact_loss_steps`` control steps.
    """

    overload_n: PositiveFloat = 15.0
    slip_mm_per_step: PositiveFloat = 6.0
    contact_loss_steps: PositiveInt = 2
    actuator_min_rad: float = 0.0
    actuator_max_rad: PositiveFloat = 4.0
    proximal_max_rad: PositiveFloat = 3.0
    distal_max_rad: PositiveFloat = 1.57

    @model_validator(mode="after")
    def _ordered_limits(self) -> FailureConfig:
        if self.actuator_min_rad >= self.actuator_max_rad:
            raise ValueError("actuator_min_rad must be below actuator_max_rad")
        return self


class HandConfig(Strict):
    """Everything that determines one simulated hand's behaviour.

    ``model`` names a registered hand design (``bench_critic/hand/spec.py``); its values fill every field
    the scenario leaves out, so ``hand: {model: rigid-palm, grasp: {grasp_load_n: 5}}`` is the first hand
    with a lighter grasp.
    """

    model: str = DEFAULT_HAND
    params: HandParams = HandParams()
    variation: VariationConfig = VariationConfig()
    control: ControlConfig = ControlConfig()
    grasp: GraspConfig = GraspConfig()
    failure: FailureConfig = FailureConfig()
    # What the data and the rollouts see of the state (bench_critic/hand/observation.py): None, the true state.
    observation: ObservationConfig | None = None

    @model_serializer(mode="wrap")
    def _without_observation(self, handler):
        out = handler(self)
        if isinstance(out, dict) and (self.observation is None or not self.observation.enabled):
            out.pop("observation", None)  # an unobserved hand's resolved form, hash and data key as before
        return out

    @classmethod
    def for_model(cls, name: str = DEFAULT_HAND, **sections) -> HandConfig:
        """The config of hand design ``name``: its values, then ``sections`` (nested mappings) over them."""
        return cls.model_validate(deep_merge({**get_hand(name).overrides, "model": name}, sections))

    @model_validator(mode="after")
    def _design_values_given(self) -> HandConfig:
        # A design's values must reach the config: ``HandConfig(model="rigid-palm")`` alone would carry the
        # default hand's geometry under another hand's name. Scenarios merge them in (bench_critic/scenario.py),
        # Python callers use ``for_model``.
        def missing(model: BaseModel, overrides: dict, prefix: str) -> list[str]:
            out = []
            for key, value in overrides.items():
                if key not in model.model_fields_set:
                    out.append(prefix + key)
                elif isinstance(value, dict):
                    out += missing(getattr(model, key), value, f"{prefix}{key}.")
            return out

        if self.model in HANDS:
            absent = missing(self, get_hand(self.model).overrides, "")
            if absent:
                raise ValueError(f"hand model {self.model!r} sets {', '.join(absent)}: build the config with "
                                 f"HandConfig.for_model({self.model!r}, ...) or from a scenario")
        return self

    @field_validator("model")
    @classmethod
    def _registered(cls, name: str) -> str:
        get_hand(name)  # ValueError naming the registered hands
        return name

    @property
    def design(self) -> HandModel:
        """The registered hand design this config is an instance of."""
        return get_hand(self.model)

    @property
    def spec(self) -> SystemSpec:
        return self.design.spec
