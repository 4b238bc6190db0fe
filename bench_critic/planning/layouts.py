"""A family of layouts (``planning.family``): the scenario's goals posed at many seeded places instead of one.

Each layout applies one rigid transform (:class:`Pose`: a rotation about the first listed goal's centre, then a
shift of that centre to a point drawn from the workspace estimate) to every listed goal together with its
obstacles, so the distances between a goal and its obstacles stay the shipped ones, and draws the scenario's
random goals afresh (:func:`random_goals`, as the single-layout scenario draws them). Layout ``l`` draws from its
own stream, ``generator(seed, "layouts", family.seed, l)``: the first layouts stay the same when more are asked
for. A draw is kept only when

- it lies inside the workspace estimate: every goal's success disc and every obstacle's outline lie in cells the
  data visited;
- every horseshoe keeps the mouth rule (``family.mouth_offset_deg``): the angle between its mouth and the bearing
  from its centre to the start lies in the given range, with the start outside the horseshoe; the shipped
  layout must keep the rule too, so the rule is the shipped one's (the shipped horseshoe's mouth is 101 degrees
  from the start's bearing: the straight line from the grasp runs into its wall);
- each goal is a valid problem (:class:`Problem`) and reachable from the start through the valid workspace
  (:func:`bench_critic.planning.reachability.goal_reachability`).

Draws are rejected up to ``family.max_tries`` per layout; a layout that finds no fit raises
:class:`ProblemError` naming the field and what the rejected draws failed. Each kept layout's goals become
problems of their own (one goal index each, layout by layout), each recording its layout in ``Problem.extras``.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from bench_critic.planning.config import (
    FamilySpec,
    GoalSpec,
    HorseshoeSpec,
    ObstacleSpec,
    PlanningConfig,
    RandomGoalsSpec,
)
from bench_critic.planning.problem import Problem, ProblemError, Workspace
from bench_critic.planning.reachability import goal_reachability
from bench_critic.seeding import generator

STREAM = "layouts"
_RING = np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 32, endpoint=False)), np.sin(a)], axis=1)


@dataclass(frozen=True)
class Pose:
    """A rigid transform of the plane: rotate by ``rotation_deg`` about ``pivot``, then move ``pivot`` to ``target``."""

    pivot: tuple[float, float]
    target: tuple[float, float]
    rotation_deg: float

    def apply(self, xy) -> np.ndarray:
        t = np.radians(self.rotation_deg)
        rot = np.array([[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]])
        return (np.asarray(xy, dtype=float) - np.asarray(self.pivot)) @ rot.T + np.asarray(self.target)

    def point(self, xy) -> tuple[float, float]:
        x, y = self.apply(xy)
        return float(x), float(y)

    def obstacle(self, spec: ObstacleSpec) -> ObstacleSpec:
        if spec.circle is not None:
            return ObstacleSpec(circle={"center": self.point(spec.circle.center), "radius": spec.circle.radius})
        if spec.polygon is not None:
            return ObstacleSpec(polygon=[self.point(v) for v in spec.polygon])
        h = spec.horseshoe
        return ObstacleSpec(horseshoe={**h.model_dump(), "center": self.point(h.center),
                                       "direction_deg": float((h.direction_deg + self.rotation_deg) % 360.0)})

    def goal(self, spec: GoalSpec) -> GoalSpec:
        return GoalSpec(center=self.point(spec.center), radius=spec.radius, success_radius=spec.success_radius,
                        obstacles=[self.obstacle(ob) for ob in spec.obstacles])

    def extras(self) -> dict:
        return {"rotation_deg": float(self.rotation_deg),
                "shift_mm": [float(self.target[0] - self.pivot[0]), float(self.target[1] - self.pivot[1])]}


@dataclass(frozen=True)
class Layout:
    """One kept layout: its goals (the listed ones moved, then the random ones), their problems, its pose (None
    without listed goals) and the draws it took."""

    index: int
    goals: list[GoalSpec]
    problems: list[Problem]
    pose: Pose | None
    tries: int


def mouth_offset_deg(h: HorseshoeSpec, start) -> float:
    """The angle (degrees, in [0, 180]) between the horseshoe's mouth and the bearing from its centre to ``start``."""
    bearing = np.degrees(np.arctan2(start[1] - h.center[1], start[0] - h.center[0]))
    return float(abs((h.direction_deg - bearing + 180.0) % 360.0 - 180.0))


def keeps_mouth_rule(goal: GoalSpec, start, rule: tuple[float, float]) -> bool:
    """Whether every horseshoe of ``goal`` has its mouth within ``rule`` degrees of the start's bearing and the start
    outside it."""
    for ob in goal.obstacles:
        h = ob.horseshoe
        if h is None:
            continue
        if np.hypot(start[0] - h.center[0], start[1] - h.center[1]) <= h.outer_radius:
            return False
        if not rule[0] <= mouth_offset_deg(h, start) <= rule[1]:
            return False
    return True


def _dense(outline: np.ndarray, step: float) -> np.ndarray:
    """The closed outline's vertices and points along its edges at most ``step`` apart."""
    nxt = np.roll(outline, -1, axis=0)
    n = np.maximum(1, np.ceil(np.linalg.norm(nxt - outline, axis=1) / step).astype(int))
    return np.concatenate([a + np.linspace(0, 1, k, endpoint=False)[:, None] * (b - a)
                           for a, b, k in zip(outline, nxt, n, strict=True)])


def inside_workspace(goal: GoalSpec, workspace: Workspace) -> bool:
    """Whether the goal's success disc and every obstacle's outline lie in cells the data visited."""
    centre = np.asarray(goal.center, dtype=float)
    points = [centre[None], centre + goal.success_radius * _RING]
    points += [_dense(ob.build().outline(), workspace.cell_mm / 2) for ob in goal.obstacles]
    return bool(workspace.contains(np.concatenate(points)).all())


def random_goals(spec: RandomGoalsSpec, clearance_mm: float, workspace: Workspace, start: np.ndarray,
                 rng: np.random.Generator) -> list[GoalSpec]:
    """Goals whose disc lies in the workspace, away from the start, each with random disc obstacles."""
    centres = workspace.cell_centres()
    ring = spec.radius * np.stack([np.cos(a := np.linspace(0, 2 * np.pi, 16, endpoint=False)), np.sin(a)], axis=1)
    inside = workspace.contains(centres[:, None, :] + ring[None]).all(axis=1)
    far = np.linalg.norm(centres - start[:2], axis=1) >= spec.min_start_distance_mm
    pool = centres[inside & far]
    if len(pool) < spec.count:
        raise ProblemError(f"planning.random_goals: only {len(pool)} workspace cells can hold a goal of radius "
                           f"{spec.radius} mm at least {spec.min_start_distance_mm} mm from the start")
    goals: list[GoalSpec] = []
    for idx in rng.permutation(len(pool)):
        centre = pool[idx]
        if any(np.linalg.norm(centre - np.asarray(g.center)) < 2 * spec.success_radius for g in goals):
            continue
        obstacles = []
        tries = 0
        while len(obstacles) < spec.obstacles and tries < 1000:
            tries += 1
            c = workspace.sample(rng, 1)[0]
            keep_goal = np.linalg.norm(c - centre) > spec.success_radius + spec.obstacle_radius + clearance_mm
            keep_start = np.linalg.norm(c - start[:2]) > spec.obstacle_radius + clearance_mm + 1.0
            if keep_goal and keep_start:
                obstacles.append({"circle": {"center": (float(c[0]), float(c[1])), "radius": spec.obstacle_radius}})
        goals.append(GoalSpec(center=(float(centre[0]), float(centre[1])), radius=spec.radius,
                              success_radius=spec.success_radius, obstacles=obstacles))
        if len(goals) == spec.count:
            break
    if len(goals) < spec.count:
        raise ProblemError(f"planning.random_goals: could place only {len(goals)} of {spec.count} separated goals")
    return goals


def pose_problem(cfg: PlanningConfig, spec: GoalSpec, workspace: Workspace, start: np.ndarray, load_range,
                 name: str, extras: dict | None = None) -> Problem:
    """The planning problem of goal ``spec`` under the scenario's validity settings (raises ProblemError)."""
    return Problem(start=start, goal_center=np.array(spec.center), goal_radius=spec.radius,
                   obstacles=[ob.build() for ob in spec.obstacles], workspace=workspace,
                   clearance_mm=cfg.clearance_mm, failure_threshold=cfg.failure_threshold,
                   success_radius=spec.success_radius, load_range=load_range, name=name, extras=extras or {})


def _targets(family: FamilySpec, workspace: Workspace) -> np.ndarray:
    """The workspace cells the first listed goal's centre may move into."""
    cells = workspace.cell_centres()
    if family.region is not None:
        (x0, y0), (x1, y1) = family.region
        cells = cells[(cells[:, 0] >= x0) & (cells[:, 0] <= x1) & (cells[:, 1] >= y0) & (cells[:, 1] <= y1)]
    if not len(cells):
        raise ProblemError(f"planning.family.region: no cell of the workspace estimate lies in "
                           f"{[list(c) for c in family.region]}")
    return cells


def _check_shipped(cfg: PlanningConfig, start: np.ndarray) -> None:
    rule = cfg.family.mouth_offset_deg
    if rule is None:
        return
    for g, goal in enumerate(cfg.goals):
        if not keeps_mouth_rule(goal, start, rule):
            offsets = ", ".join(f"{mouth_offset_deg(ob.horseshoe, start):.1f}" for ob in goal.obstacles if ob.horseshoe)
            raise ProblemError(f"planning.family.mouth_offset_deg: the shipped layout breaks its own rule: "
                               f"planning.goals[{g}]'s horseshoe opens {offsets} degrees from the bearing to the "
                               f"start {np.round(start[:2], 2).tolist()} (or holds the start), outside "
                               f"[{rule[0]:g}, {rule[1]:g}]")


_REASONS = {"outside": "outside the workspace estimate", "mouth": "against the mouth rule",
            "placement": "random goals not placed", "invalid": "not a valid problem",
            "cut_off": "a goal cut off from the start"}


def _draw(cfg: PlanningConfig, index: int, workspace: Workspace, start: np.ndarray, load_range, seed: int,
          targets: np.ndarray) -> Layout:
    family = cfg.family
    rng = generator(seed, STREAM, family.seed, index)
    rejected: Counter[str] = Counter()
    last = ""
    for tries in range(1, family.max_tries + 1):
        pose, goals = None, []
        if cfg.goals:
            theta = float(rng.uniform(*family.rotation_deg))
            target = targets[rng.integers(len(targets))] + (rng.random(2) - 0.5) * workspace.cell_mm
            pose = Pose(tuple(cfg.goals[0].center), (float(target[0]), float(target[1])), theta)
            goals = [pose.goal(g) for g in cfg.goals]
            if not all(inside_workspace(g, workspace) for g in goals):
                rejected["outside"] += 1
                continue
            rule = family.mouth_offset_deg
            if rule is not None and not all(keeps_mouth_rule(g, start, rule) for g in goals):
                rejected["mouth"] += 1
                continue
        if cfg.random_goals is not None:
            try:
                goals += random_goals(cfg.random_goals, cfg.clearance_mm, workspace, start, rng)
            except ProblemError as err:
                rejected["placement"], last = rejected["placement"] + 1, str(err)
                continue
        extras = {"layout": index, **(pose.extras() if pose is not None else {})}
        try:
            problems = [pose_problem(cfg, g, workspace, start, load_range, _name(index, k, len(cfg.goals)), extras)
                        for k, g in enumerate(goals)]
        except ProblemError as err:
            rejected["invalid"], last = rejected["invalid"] + 1, str(err)
            continue
        if not all(goal_reachability(p).reachable for p in problems):
            rejected["cut_off"] += 1
            continue
        return Layout(index, goals, problems, pose, tries)
    why = ", ".join(f"{n} {_REASONS[k]}" for k, n in rejected.most_common())
    raise ProblemError(f"planning.family: layout {index} found no fit in {family.max_tries} draws "
                       f"(planning.family.max_tries; {why}{f'; last: {last}' if last else ''}), so only {index} of "
                       f"the {family.layouts} layouts (planning.family.layouts) fit: widen planning.family.region or "
                       "rotation_deg, relax planning.family.mouth_offset_deg, ask for fewer layouts, or collect data "
                       "that cover more of the workspace (data.episodes, planning.workspace)")


def _name(layout: int, k: int, listed: int) -> str:
    what = f"planning.goals[{k}] moved" if k < listed else f"random goal {k - listed}"
    return f"planning.family layout {layout}: {what}"


def draw_layouts(cfg: PlanningConfig, workspace: Workspace, start: np.ndarray, load_range, seed: int) -> list[Layout]:
    """The ``cfg.family.layouts`` layouts of the scenario's goals (see the module), from root ``seed``."""
    if cfg.family is None:
        raise ValueError("draw_layouts: the planning section has no family")
    _check_shipped(cfg, start)
    targets = _targets(cfg.family, workspace) if cfg.goals else np.zeros((0, 2))
    return [_draw(cfg, i, workspace, start, load_range, seed, targets) for i in range(cfg.family.layouts)]
