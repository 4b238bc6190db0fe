"""The ``planning`` section of a scenario: goals, obstacles, the workspace estimate and the planner."""

from __future__ import annotations

from typing import Annotated

from pydantic import Field, SerializeAsAny, ValidationError, field_validator, model_serializer, model_validator

from bench_critic.config_base import MAX_COUNT, PositiveFloat, PositiveInt, Strict
from bench_critic.evaluation.modes import DEFAULT_EXECUTION, EXECUTIONS, ExecutionConfig
from bench_critic.planning.geometry import Circle, Obstacle, Polygon, horseshoe
from bench_critic.planning.interfaces import DEFAULT_PLANNER, PLANNERS, PlannerConfig
from bench_critic.planning.variants import VariantSpec

Point = tuple[float, float]
# The critic every plan is also scored by (``hcritic_mean_mm`` in the plans table), where a variant uses it.
YARDSTICK = "H-CRITIC"

class CircleSpec(Strict):
    center: Point
    radius: PositiveFloat


class HorseshoeSpec(Strict):
    """A ring sector around ``center`` with its opening of ``opening_deg`` facing ``direction_deg``."""

    center: Point
    inner_radius: PositiveFloat
    outer_radius: PositiveFloat
    opening_deg: Annotated[float, Field(gt=0, lt=360)] = 90.0
    direction_deg: float = 90.0

    @model_validator(mode="after")
    def _radii(self) -> HorseshoeSpec:
        if self.inner_radius >= self.outer_radius:
            raise ValueError(f"inner_radius ({self.inner_radius}) must be below outer_radius ({self.outer_radius})")
        return self


class ObstacleSpec(Strict):
    """Exactly one of ``circle``, ``polygon`` (a list of [x, y] vertices) or ``horseshoe``."""

    circle: CircleSpec | None = None
    polygon: list[Point] | None = None
    horseshoe: HorseshoeSpec | None = None

    @model_validator(mode="after")
    def _one(self) -> ObstacleSpec:
        given = [k for k in ("circle", "polygon", "horseshoe") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"an obstacle is exactly one of circle, polygon or horseshoe, got {given or 'none'}")
        if self.polygon is not None and len(self.polygon) < 3:
            raise ValueError(f"a polygon needs at least 3 vertices, got {len(self.polygon)}")
        return self

    def build(self) -> Obstacle:
        if self.circle is not None:
            return Circle(tuple(self.circle.center), self.circle.radius)
        if self.polygon is not None:
            return Polygon(self.polygon)
        h = self.horseshoe
        return horseshoe(h.center, h.inner_radius, h.outer_radius, h.opening_deg, h.direction_deg)


class GoalSpec(Strict):
    """A goal region and the obstacles of its problem. The planner stops at ``radius``; a rollout counts as
    reaching the goal within ``success_radius`` (the authors: 5.5 and 8 mm on their larger workspace)."""

    center: Point
    radius: PositiveFloat = 2.5
    success_radius: PositiveFloat = 4.0
    obstacles: list[ObstacleSpec] = []

    @model_validator(mode="after")
    def _goal_free(self) -> GoalSpec:
        if self.success_radius < self.radius:
            raise ValueError(f"success_radius ({self.success_radius}) must be at least radius ({self.radius})")
        for k, ob in enumerate(self.obstacles):
            if ob.build().signed_distance(self.center) <= 0:
                raise ValueError(f"the goal centre {tuple(self.center)} lies inside obstacles[{k}]")
        return self


class RandomGoalsSpec(Strict):
    """Goals drawn from the workspace estimate (away from the start), each with random circular obstacles."""

    count: PositiveInt = 5
    obstacles: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 6
    obstacle_radius: PositiveFloat = 1.0
    min_start_distance_mm: Annotated[float, Field(ge=0)] = 8.0
    radius: PositiveFloat = 2.5
    success_radius: PositiveFloat = 4.0


class FamilySpec(Strict):
    """A family of layouts (planning/layouts.py): each layout moves and rotates the scenario's listed goals together
    with their obstacles (one rigid transform per layout) and draws its random goals afresh, from the seeded
    stream ``layouts`` (child ``seed``, then the layout's index). A layout is kept only when it lies inside the
    workspace estimate, its goals are reachable from the start and its horseshoes keep the mouth rule; each of its
    goals becomes one more problem (goal index) of the run, so its plans pair by seed as every goal's do."""

    layouts: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 10
    seed: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 0
    # The rotation of a layout about the first listed goal's centre, uniform in this range (degrees).
    rotation_deg: tuple[float, float] = (-180.0, 180.0)
    # Where the first listed goal's centre may go: a box [[x_low, y_low], [x_high, y_high]] (mm) of the workspace,
    # or anywhere in the workspace estimate (uniform over its cells) when not given.
    region: tuple[Point, Point] | None = None
    # The mouth rule: the angle between a horseshoe's mouth (its direction_deg) and the bearing from its centre to
    # the start, in [0, 180] degrees, must lie in this range (and the start outside the horseshoe); the shipped
    # layout must keep it too. Not checked when not given.
    mouth_offset_deg: tuple[float, float] | None = None
    # Draws tried per layout before the run is refused.
    max_tries: Annotated[int, Field(ge=1, le=MAX_COUNT)] = 2000
    # The equivalence margin of the family's verdict (reports/family.py: a TOST at +/- this many points of success).
    margin_pts: Annotated[float, Field(gt=0, le=100)] = 10.0

    @model_validator(mode="after")
    def _ranges(self) -> FamilySpec:
        if self.rotation_deg[0] > self.rotation_deg[1]:
            raise ValueError(f"rotation_deg: low ({self.rotation_deg[0]}) above high ({self.rotation_deg[1]})")
        if self.region is not None and not all(lo < hi for lo, hi in zip(*self.region, strict=True)):
            raise ValueError(f"region: expected [[x_low, y_low], [x_high, y_high]] with low < high, got "
                             f"{[list(c) for c in self.region]}")
        if self.mouth_offset_deg is not None:
            lo, hi = self.mouth_offset_deg
            if not 0 <= lo <= hi <= 180:
                raise ValueError(f"mouth_offset_deg: expected 0 <= low <= high <= 180, got [{lo}, {hi}]")
        return self

    @model_serializer(mode="wrap")
    def _default_margin_left_out(self, handler):
        # The default margin is left out of the resolved form: every family scenario's hash (and so its runs and
        # results) stays what it was before the margin was a setting.
        out = handler(self)
        if isinstance(out, dict) and out.get("margin_pts") == 10.0:
            out.pop("margin_pts")
        return out


class WorkspaceSpec(Strict):
    """The valid workspace: cells of the object-position grid the collected data visited often enough."""

    cell_mm: PositiveFloat = 1.0
    min_visits: PositiveInt = 5


class PlanningConfig(Strict):
    """Planning problems, variants and rollouts of a planning scenario."""

    # What is compared (planning/variants.py): STANDARD, a registered critic's name, or {name, cost, critic}.
    variants: Annotated[list[VariantSpec], Field(min_length=1)]
    seeds: PositiveInt = 5
    rollouts: PositiveInt = 10
    goals: list[GoalSpec] = []
    random_goals: RandomGoalsSpec | None = None
    # Every goal above posed at many seeded layouts instead of one (FamilySpec); absent: the goals as given.
    family: FamilySpec | None = None
    workspace: WorkspaceSpec = WorkspaceSpec()
    # Distance kept from every obstacle (mm, the object's centre): the obstacles are drawn on the
    # centre's workspace, as in the paper's figures.
    clearance_mm: Annotated[float, Field(ge=0)] = 0.5
    # A transition is invalid where the failure classifier's probability reaches this.
    failure_threshold: Annotated[float, Field(gt=0, le=1)] = 0.5
    # A registered planner's settings (bench-critic list); ``name`` selects it, the tree planner by default.
    planner: SerializeAsAny[PlannerConfig] = Field(
        default_factory=lambda: PLANNERS.validate_config({}, default=DEFAULT_PLANNER))
    # What the recording shows in detail (nothing else depends on it): for the first ``detail_plans`` plan seeds of
    # each (goal, variant), the planner's tree, and for their first ``detail_rollouts`` rollouts the hand's pose at
    # every step (the 3-D hand and its loads). Leaving both at 1 keeps the scenario's hash as it was before they
    # existed (they are left out of it then), as does a scenario without a family.
    detail_plans: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 1
    detail_rollouts: Annotated[int, Field(ge=0, le=MAX_COUNT)] = 1
    # How each plan is executed on the hand (evaluation/modes.py): ``open_loop`` (the default, left out of the hash
    # then, as it was before there was a choice) or ``replan`` with its settings.
    execution: SerializeAsAny[ExecutionConfig] = Field(
        default_factory=lambda: EXECUTIONS.validate_config({}, default=DEFAULT_EXECUTION))

    @model_serializer(mode="wrap")
    def _detail_as_before(self, handler):
        out = handler(self)
        if isinstance(out, dict):
            for name in ("detail_plans", "detail_rollouts"):
                if out.get(name) == 1:
                    out.pop(name)
            if out.get("family", 0) is None:
                out.pop("family")
            if out.get("execution") == {"name": DEFAULT_EXECUTION}:
                out.pop("execution")
        return out

    @field_validator("planner", mode="before")
    @classmethod
    def _planner(cls, v: object) -> object:
        return PLANNERS.validate_config(v, default=DEFAULT_PLANNER)

    @field_validator("execution", mode="before")
    @classmethod
    def _execution(cls, v: object) -> object:
        return EXECUTIONS.validate_config(v, default=DEFAULT_EXECUTION)

    @model_validator(mode="after")
    def _check(self) -> PlanningConfig:
        names = [v.name for v in self.variants]
        if len(set(names)) != len(names):
            raise ValueError(f"variants must not repeat a name, got {names}")
        for v in self.variants:
            self._variant_planner(v)  # its overrides are valid settings of the scenario's planner
            self._variant_execution(v)  # and of an execution mode
        if not self.goals and self.random_goals is None:
            raise ValueError("give goals, random_goals or both")
        if self.family is not None and self.family.mouth_offset_deg is not None and not any(
                ob.horseshoe is not None for g in self.goals for ob in g.obstacles):
            raise ValueError("family.mouth_offset_deg: the mouth rule needs a horseshoe among the goals' obstacles")
        return self

    def planner_for(self, variant: str) -> PlannerConfig:
        """The planner settings the variant named ``variant`` plans with: the scenario's, with its overrides."""
        return self._variant_planner(next(v for v in self.variants if v.name == variant))

    def execution_for(self, variant: str) -> ExecutionConfig:
        """How the variant named ``variant`` executes its plans: the scenario's execution, or its own."""
        return self._variant_execution(next(v for v in self.variants if v.name == variant))

    @property
    def replans(self) -> bool:
        """Whether any variant's execution plans again on the way (the run then stores its replans)."""
        return any(self.execution_for(v.name).replans for v in self.variants)

    def _variant_execution(self, v: VariantSpec) -> ExecutionConfig:
        if not v.execution:
            return self.execution
        base = self.execution.model_dump() if v.execution.get("name", self.execution.name) == self.execution.name \
            else {}
        try:
            return EXECUTIONS.validate_config({**base, **v.execution}, default=DEFAULT_EXECUTION)
        except (ValidationError, ValueError) as err:
            raise _override_error(v, "execution", err) from None

    def _variant_planner(self, v: VariantSpec) -> PlannerConfig:
        if not v.planner:
            return self.planner
        if "name" in v.planner and v.planner["name"] != self.planner.name:
            raise ValueError(f"variant {v.name!r}: planner.name: a variant plans with the scenario's planner "
                             f"({self.planner.name!r}); give another planner its own scenario")
        try:
            return PLANNERS.validate_config({**self.planner.model_dump(), **v.planner}, default=DEFAULT_PLANNER)
        except ValidationError as err:
            raise _override_error(v, "planner", err) from None


def _override_error(v: VariantSpec, section: str, err: Exception) -> ValueError:
    """A variant's ``section`` override that its registry refused: each problem with its field, under the variant."""
    errors = err.errors(include_url=False) if isinstance(err, ValidationError) else [{"loc": (), "msg": str(err)}]
    what = "; ".join(f"{section}.{'.'.join(map(str, e['loc'])) or '(settings)'}: {e['msg']}" for e in errors)
    return ValueError(f"variant {v.name!r}: {what}")

