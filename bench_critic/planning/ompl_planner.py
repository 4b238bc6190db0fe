"""OMPL's kinodynamic planners on the learned model, side by side with the tree planner (the ``ompl`` extra).

``ompl-rrt`` is OMPL's control::RRT (C++); ``ompl-sst`` is SST (Li, Littlefield & Bekris 2016) run inside OMPL as a
Python ``base.Planner`` (why below). Both take the tree planner's problem, dynamics, cost and classifier and return
its :class:`~bench_critic.planning.planner.Plan`, rolled out and reported the same way:

* **States** (x, y[, loads]): a ``RealVectorStateSpace`` on the workspace's box (and ``load_range``), loads stored
  times ``load_weight_mm_per_n`` so that OMPL's Euclidean distance (nearest neighbours, SST's radii) is the tree
  planner's nearness metric. **Controls**: a ``RealVectorControlSpace`` on [-1, 1]^2.
* **Propagator**: the learned ``dynamics.rollout``, one model step per propagation step (step size 1, a control held
  ``duration`` = (min, max) steps). A transition whose failure probability (the classifier's, on state and control)
  reaches the threshold propagates to a NaN state, which the validity checker (which sees no control) refuses, so
  ``propagateWhileValid`` stops before it. **Validity**: ``Problem.valid_positions`` at every propagated step.
* **Goal**: a Python ``GoalSampleableRegion``, the goal disc, sampled uniformly. **Objective**: :class:`PathLength`, a
  Python ``OptimizationObjective`` (the bindings have a trampoline): the object's planar distance (mm), no loads.
* **Seeds**: ``util.RNG.setSeed`` from the solve seed before anything of OMPL's is allocated (OMPL logs that a late
  reseed is not deterministic; it is for the RNGs created after it, all of a solve's): with an iteration or
  propagation budget (no wall-clock limit) the same seed gives the same plan.
* A plan ends at its first step inside the goal disc (as the tree planner's); its states are the propagator's own
  predictions (its actions rolled through the dynamics reproduce them); its cost is the registered cost's.

What ompl 2.0.1's Python bindings cannot do:

* ``control.SST(si)`` raises "no constructor defined" (py-bindings/control/planners/sst/SST.cpp binds the name only;
  PDST likewise) and SST's setters (goal bias, selection and pruning radius) are not bound; an allocator would have
  to construct one, and ``tools.SelfConfig`` allocates only KPIECE1 or RRT. So ``ompl-sst`` is OMPL's
  control::SST::solve step for step in Python (best-near selection, a random control for a random duration through
  ``SpaceInformation.propagateWhileValid``, witnesses keeping their cheapest representative, inactive leaves removed)
  on OMPL's samplers, RNG, propagation and problem definition, with numpy nearest neighbours. It departs from OMPL's
  SST as the tree planner does: an edge entering the goal disc ends at its first step inside, and an edge costs the
  registered cost over its propagated steps (OMPL's SST takes ``motionCost`` of its end states, a chord).
* OMPL's objective API has no call with what a critic needs, (x, u, n) and the branch's past actions:
  ``motionCost(s1, s2)`` sees two states, ``controlCost(c, steps)`` a control, and ``controlMotionCost`` (in the
  trampoline) no 2.0.1 planner calls. The Python SST costs edges with the registered cost, critic costs included (its
  pruning keeps SST's guarantee for additive ones: path_length, accumulated); control::RRT does not optimize (it
  stops at its first solution) and its plan is costed afterwards.
* ``Planner.params()`` and ``getPlannerProgressProperties()`` return unbound types (no parameters by name) and
  ``setIntermediateSolutionCallback`` takes no Python callable.
"""

from __future__ import annotations

import functools
import math
import time
from types import SimpleNamespace
from typing import Annotated, Literal

import numpy as np
from pydantic import Field, model_validator

from bench_critic.config_base import PositiveFloat, PositiveInt
from bench_critic.plan_names import NO_SOLUTION, SOLVED
from bench_critic.planning.costs import path_length_mm
from bench_critic.planning.geometry import obstacle_clearance
from bench_critic.planning.interfaces import PLANNERS, Branch, Cost, PlannerConfig
from bench_critic.planning.planner import Plan, PlanStats
from bench_critic.planning.problem import Problem

DEPENDENCY = "ompl==2.0.1"  # the ``ompl`` extra: pip install 'bench-critic[ompl]'


class OmplPlannerConfig(PlannerConfig):
    """Settings both OMPL planners share."""

    # Budgets: planner iterations, model steps propagated, wall-clock seconds; planning stops when one is spent.
    iterations: PositiveInt | None = 4000
    propagations: PositiveInt | None = None
    time_limit_s: PositiveFloat | None = None
    goal_bias: Annotated[float, Field(ge=0, le=1)] = 0.05  # OMPL's default
    # A control is held for a number of model steps drawn from this range (the tree planner's ``duration``).
    duration: tuple[PositiveInt, PositiveInt] = (1, 10)
    # The state-space metric: mm of position per N of tendon load (the tree planner's nearness metric).
    load_weight_mm_per_n: PositiveFloat = 0.5

    @model_validator(mode="after")
    def _valid(self) -> OmplPlannerConfig:
        if self.duration[0] > self.duration[1]:
            raise ValueError(f"duration must be (low, high) with low <= high, got {self.duration}")
        if self.iterations is None and self.propagations is None and self.time_limit_s is None:
            raise ValueError("give at least one budget: iterations, propagations or time_limit_s")
        return self


class OmplSSTConfig(OmplPlannerConfig):
    """SST's settings: best-near selection within ``selection_radius``, one witness per ``pruning_radius``."""

    name: Literal["ompl-sst"] = "ompl-sst"
    selection_radius: PositiveFloat = 2.0
    pruning_radius: PositiveFloat = 1.0


class OmplRRTConfig(OmplPlannerConfig):
    name: Literal["ompl-rrt"] = "ompl-rrt"


@functools.cache
def _ompl() -> SimpleNamespace:
    """OMPL's modules and the Python subclasses of its types (built on first use: the module imports without OMPL)."""
    try:
        from ompl import base as ob
        from ompl import control as oc
        from ompl import util as ou
    except ImportError as err:
        raise ImportError(f"the ompl-* planners need OMPL's Python bindings ({DEPENDENCY}): {err}") from None

    class Goal(ob.GoalSampleableRegion):
        """The goal disc: planar distance to its centre, satisfied within its radius; samples uniform on it."""

        def __init__(self, si, problem: Problem, load_bounds: np.ndarray, rng: np.random.Generator):
            super().__init__(si)
            self.setThreshold(problem.goal_radius)
            self.centre, self.radius, self.loads, self.rng = problem.goal_center, problem.goal_radius, load_bounds, rng

        def distanceGoal(self, state) -> float:  # noqa: N802 (OMPL's names)
            return math.hypot(state[0] - self.centre[0], state[1] - self.centre[1])

        def sampleGoal(self, state) -> None:  # noqa: N802
            r, a = self.radius * math.sqrt(self.rng.random()), self.rng.uniform(0.0, 2 * math.pi)
            state[0], state[1] = self.centre[0] + r * math.cos(a), self.centre[1] + r * math.sin(a)
            for i, (lo, hi) in enumerate(self.loads):
                state[2 + i] = self.rng.uniform(lo, hi)

        def maxSampleCount(self) -> int:  # noqa: N802
            return 2**31 - 1

    class PathLength(ob.OptimizationObjective):
        """The object's path length (mm): the planar distance between states, loads not counted."""

        def motionCost(self, s1, s2):  # noqa: N802
            return ob.Cost(math.hypot(s1[0] - s2[0], s1[1] - s2[1]))

        def stateCost(self, state):  # noqa: N802
            return ob.Cost(0.0)

    class SST(ob.Planner):
        """SST as a Python OMPL planner: ``solve`` runs :meth:`_Run.sst`."""

        def __init__(self, si, run: _Run):
            super().__init__(si, "SST")
            self.run = run

        def solve(self, ptc):
            return self.run.sst(ptc)

    return SimpleNamespace(ob=ob, oc=oc, ou=ou, Goal=Goal, PathLength=PathLength, SST=SST)


class OmplPlanner:
    """An OMPL planner over ``dynamics`` (``rollout(states (B, D), actions (B, T, 2)) -> (B, T + 1, D)``), with the
    optional ``classifier`` (``prob(states, actions)``) and a registered ``cost``: the tree planner's protocol."""

    def __init__(self, problem: Problem, dynamics, cost: Cost, config: OmplPlannerConfig, classifier=None):
        self.problem, self.dynamics, self.cost, self.config, self.classifier = problem, dynamics, cost, config, \
            classifier
        self.dim = len(problem.start)
        if self.dim > 2 and problem.load_range is None:
            raise ValueError("a problem whose states carry loads needs its load_range for sampling")
        self.scale = np.concatenate([np.ones(2), np.full(self.dim - 2, config.load_weight_mm_per_n)])
        self.algorithm = "sst" if isinstance(config, OmplSSTConfig) else "rrt"
        _ompl()  # without OMPL, fail here with the extra to install

    def solve(self, seed: int | np.random.SeedSequence, iterations: int | None = None,
              time_limit_s: float | None = None) -> Plan:
        o, seq = _ompl(), seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        level = o.ou.getLogLevel()
        o.ou.setLogLevel(o.ou.LogLevel.LOG_NONE)  # the reseed's message (see the module's docstring)
        o.ou.RNG.setSeed(int(seq.generate_state(1)[0]) or 1)
        o.ou.setLogLevel(o.ou.LogLevel.LOG_WARN)
        try:
            return _Run(self, o, np.random.default_rng(seq), iterations or self.config.iterations,
                        time_limit_s if time_limit_s is not None else self.config.time_limit_s).solve()
        finally:
            o.ou.setLogLevel(level)


PLANNERS.register("ompl-sst", OmplPlanner, config=OmplSSTConfig,
                  summary="SST (asymptotically near-optimal) inside OMPL on the learned model (the ompl extra)")
PLANNERS.register("ompl-rrt", OmplPlanner, config=OmplRRTConfig,
                  summary="OMPL's control::RRT on the learned model (the ompl extra)")


class _Nodes:
    """SST's motions: numpy columns that double their capacity as motions are added."""

    def __init__(self, dim: int, n_h: int):
        self.n = 0
        self.cols = dict(q=np.zeros((64, dim)), x=np.zeros((64, dim)), cost=np.zeros(64), length=np.zeros(64),
                         parent=np.full(64, -1), depth=np.zeros(64, int), steps=np.zeros(64, int),
                         children=np.zeros(64, int), action=np.zeros((64, 2)), duration=np.zeros(64, int),
                         selectable=np.zeros(64, bool), hist=np.zeros((64, n_h, 2)))

    def __getattr__(self, name: str) -> np.ndarray:
        return self.__dict__["cols"][name]

    def add(self, **values) -> int:
        if self.n == len(self.cost):
            self.cols = {k: np.concatenate([v, np.zeros_like(v)]) for k, v in self.cols.items()}
        for k, v in values.items():
            self.cols[k][self.n] = v
        self.cols["selectable"][self.n] = True
        self.n += 1
        return self.n - 1


class _Run:
    """One solve: OMPL's space information, propagator and validity checker on the learned model, and the plan."""

    def __init__(self, planner: OmplPlanner, o: SimpleNamespace, rng: np.random.Generator, iterations: int | None,
                 time_limit_s: float | None):
        self.pl, self.o, self.p, self.cfg, self.cost = planner, o, planner.problem, planner.config, planner.cost
        self.iterations, self.time_limit_s, self.dim = iterations, time_limit_s, planner.dim
        self.stats, self.memo, self.checks, self.stopped = PlanStats(), {}, 0, False
        lo, hi = self._bounds()
        space = o.ob.RealVectorStateSpace(self.dim)
        space.setBounds(self.box(lo * planner.scale, hi * planner.scale))
        cspace = o.oc.RealVectorControlSpace(space, 2)
        cspace.setBounds(self.box(-np.ones(2), np.ones(2)))
        self.si = si = o.oc.SpaceInformation(space, cspace)
        si.setStatePropagator(self.propagate)
        si.setStateValidityChecker(self.valid)
        si.setPropagationStepSize(1.0)
        si.setMinMaxControlDuration(*self.cfg.duration)
        self.ss, start = o.oc.SimpleSetup(si), si.allocState()
        self.write(start, self.p.start * planner.scale)
        self.ss.setStartState(start)
        self.goal = o.Goal(si, self.p, np.stack([lo[2:], hi[2:]], axis=1) * planner.scale[2:, None], rng)
        self.ss.setGoal(self.goal)
        self.ss.setOptimizationObjective(o.PathLength(si))

    def _bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The state space's box (unscaled): the workspace's (and ``load_range``), widened to hold the start."""
        ws, start = self.p.workspace, self.p.start
        ny, nx = ws.mask.shape
        lo, hi = [ws.x0, ws.y0], [ws.x0 + nx * ws.cell_mm, ws.y0 + ny * ws.cell_mm]
        if self.dim > 2:
            lo, hi = lo + list(np.ravel(self.p.load_range[0])), hi + list(np.ravel(self.p.load_range[1]))
        lo, hi = np.minimum(np.asarray(lo, float), start), np.maximum(np.asarray(hi, float), start)
        return lo, np.maximum(hi, lo + 1e-6)

    def box(self, lo, hi):
        bounds = self.o.ob.RealVectorBounds(len(lo))
        bounds.low, bounds.high = np.asarray(lo, float).tolist(), np.asarray(hi, float).tolist()
        return bounds

    # ------------------------------------------------------------------ OMPL's callbacks
    def read(self, state) -> np.ndarray:
        return np.array([state[i] for i in range(self.dim)])

    def write(self, state, values) -> None:
        for i in range(self.dim):
            state[i] = float(values[i])

    def propagate(self, start, control, duration: float, result) -> None:
        """The model's steps from ``start`` holding ``control`` (one per unit of ``duration``), each remembered by
        (state, control) so a plan's per-step states are exactly the ones OMPL checked."""
        q, u = self.read(start), np.array([control[0], control[1]])
        scale, ub = self.pl.scale, u.tobytes()
        for _ in range(int(round(duration))):
            x = q / scale
            nxt = self.pl.dynamics.rollout(x[None], u[None, None])[0, 1]
            self.stats.model_calls += 1
            self.stats.model_transitions += 1
            if self.pl.classifier is not None:
                self.stats.classifier_calls += 1
                if self.pl.classifier.prob(x[None], u[None])[0] >= self.p.failure_threshold:
                    nxt = np.full(self.dim, np.nan)
            key, q = (q.tobytes(), ub), nxt * scale
            self.memo[key] = (nxt, q)
        self.write(result, q)

    def valid(self, state) -> bool:
        x, y = state[0], state[1]
        return math.isfinite(x) and math.isfinite(y) and bool(self.p.valid_positions(np.array([[x, y]]))[0])

    def stop(self) -> bool:
        """OMPL's termination condition (evaluated once an iteration): a budget is spent."""
        self.checks, spent, limit = self.checks + 1, self.cfg.propagations, self.time_limit_s
        self.stopped = bool((self.iterations is not None and self.checks > self.iterations)
                            or (spent is not None and self.stats.model_transitions >= spent)
                            or (limit is not None and time.perf_counter() - self.t0 > limit))
        return self.stopped

    def walk(self, q: np.ndarray, u: np.ndarray, steps: int) -> tuple[np.ndarray, np.ndarray]:
        """The remembered propagation from OMPL state ``q`` under ``u``: (steps, D) states and OMPL states."""
        rows = []
        for _ in range(steps):
            rows.append(self.memo[(q.tobytes(), u.tobytes())])
            q = rows[-1][1]
        return tuple(np.array([r[k] for r in rows]).reshape(steps, self.dim) for k in (0, 1))

    def edge(self, x0, hist, parent_cost: float, parent: Branch, u, dur: int, traj) -> tuple[float, float, float]:
        """(edge value, child cost, edge length) of holding ``u`` for ``dur`` steps along ``traj`` (dur + 1, D)."""
        h = hist[None] if self.cost.n_history else None
        e = float(self.cost.edge(x0[None], u[None], np.array([dur]), h, [traj])[0])
        self.stats.critic_calls += int(self.cost.queries_per_edge)
        length = path_length_mm(traj)
        return e, float(self.cost.accumulate(parent_cost, e, parent, Branch(1, dur, length))), length

    def inflated_clear(self, x0, hist, u, dur: int, traj) -> bool:
        """Whether the edge keeps the clearance plus the cost's inflation (a risk-aware cost's) from obstacles."""
        h = hist[None] if self.cost.n_history else None
        margin = self.cost.inflation(x0[None], u[None], np.array([dur]), h) if self.p.obstacles else None
        self.stats.critic_calls += margin is not None
        return margin is None or bool((obstacle_clearance(self.p.obstacles, traj[1:, :2])
                                       >= self.p.clearance_mm + float(np.asarray(margin)[0])).all())

    def history(self, hist, u, dur: int) -> np.ndarray:
        n_h = self.cost.n_history
        return np.concatenate([hist, np.repeat(u[None], dur, 0)])[-n_h:] if n_h else hist

    # ------------------------------------------------------------------ the solve
    def solve(self) -> Plan:
        o, stats = self.o, self.stats
        planner = o.oc.RRT(self.si) if self.pl.algorithm == "rrt" else o.SST(self.si, self)
        if self.pl.algorithm == "rrt":
            planner.setGoalBias(self.cfg.goal_bias)
        self.ss.setPlanner(planner)
        self.t0 = time.perf_counter()
        try:
            self.ss.solve(o.ob.PlannerTerminationCondition(self.stop))
            stats.plan_time_s = time.perf_counter() - self.t0
            stats.iterations = self.checks - int(self.stopped)
            if self.pl.algorithm == "rrt":
                data = o.ob.PlannerData(self.si)
                planner.getPlannerData(data)
                stats.nodes, stats.candidates = data.numVertices(), stats.iterations
                stats.invalid_candidates = stats.iterations - (stats.nodes - 1)
            plan = self.plan(self.ss.getSolutionPath() if self.ss.haveExactSolutionPath() else None)
            if self.pl.algorithm == "rrt" and plan.solved:
                stats.solutions, stats.iteration_to_first, stats.time_to_first_s = 1, stats.iterations, \
                    stats.plan_time_s
                stats.best_cost_trace.append((stats.iterations, stats.plan_time_s, plan.cost, plan.path_length_mm))
            return plan
        finally:
            self.ss.clear()
            del self.ss, self.goal, self.si, planner

    def plan(self, path) -> Plan:
        """The plan along OMPL's solution ``path`` (None: no solution), ending at its first step inside the goal."""
        p, stats, n_h = self.p, self.stats, self.cost.n_history
        if path is None:
            empty = np.zeros((0, 2))
            return Plan(NO_SOLUTION, p.start[None].copy(), empty, empty, np.zeros(0, dtype=np.int64), np.zeros(0),
                        float("nan"), float("nan"), stats)
        states, controls, durations = path.getStates(), path.getControls(), path.getControlDurations()
        rows, segs = [p.start[None]], []
        cost, length, hist = 0.0, 0.0, p.history(n_h)  # the actions before the start (a replan's)
        for i, control in enumerate(controls):
            u = np.array([control[0], control[1]])
            xs, _ = self.walk(self.read(states[i]), u, int(round(durations[i])))
            inside = p.in_goal(xs[:, :2])
            if inside.any():
                xs = xs[:int(inside.argmax()) + 1]
            traj = np.concatenate([rows[-1][-1:], xs])
            steps = sum(d for _, d, _ in segs)
            e, cost, edge_length = self.edge(traj[0], hist, cost, Branch(i, steps, length), u, len(xs), traj)
            length, hist = length + edge_length, self.history(hist, u, len(xs))
            rows.append(xs)
            segs.append((u, len(xs), e))
            if inside.any():
                break
        seg_a, seg_d = np.array([s[0] for s in segs]).reshape(-1, 2), np.array([s[1] for s in segs], dtype=np.int64)
        return Plan(SOLVED, np.concatenate(rows), np.repeat(seg_a, seg_d, axis=0), seg_a, seg_d,
                    np.array([s[2] for s in segs]), cost, length, stats)

    def sst(self, ptc):
        """OMPL's control::SST::solve (see the module's docstring for its two departures)."""
        o, si, cfg, stats, p, scale = self.o, self.si, self.cfg, self.stats, self.p, self.pl.scale
        sampler, controls, rng = si.allocStateSampler(), si.allocControlSampler(), o.ou.RNG()
        rstate, sstate, rctrl = si.allocState(), si.allocState(), si.allocControl()
        nodes = _Nodes(self.dim, self.cost.n_history)
        wq, wrep = np.zeros((64, self.dim)), np.zeros(64, int)  # witnesses: positions and representatives
        nodes.add(q=p.start * scale, x=p.start, hist=p.history(self.cost.n_history))
        wq[0], wrep[0], n_w = p.start * scale, 0, 1
        best, best_node, removed, it = np.inf, -1, 0, 0
        while not ptc():
            it += 1
            (self.goal.sampleGoal if rng.uniform01() < cfg.goal_bias else sampler.sampleUniform)(rstate)
            node = self.select(nodes, self.read(rstate))
            controls.sample(rctrl)
            cd = rng.uniformInt(*cfg.duration)
            self.write(sstate, nodes.q[node])
            stats.candidates += 1
            if si.propagateWhileValid(sstate, rctrl, cd, rstate) != cd:
                stats.invalid_candidates += 1
                continue
            u = np.array([rctrl[0], rctrl[1]])
            xs, qs = self.walk(nodes.q[node], u, cd)
            inside = p.in_goal(xs[:, :2])
            dur = int(inside.argmax()) + 1 if inside.any() else cd
            traj, x0, hist = np.concatenate([nodes.x[node][None], xs[:dur]]), nodes.x[node], nodes.hist[node]
            if not self.inflated_clear(x0, hist, u, dur, traj):
                stats.invalid_candidates += 1
                continue
            parent = Branch(nodes.depth[node], nodes.steps[node], nodes.length[node])
            _, cost, edge_length = self.edge(x0, hist, nodes.cost[node], parent, u, dur, traj)
            q = qs[dur - 1]
            d = np.linalg.norm(wq[:n_w] - q, axis=1)
            w = int(np.argmin(d))
            if d[w] > cfg.pruning_radius:  # a new witness, represented by the new motion
                if n_w == len(wq):
                    wq, wrep = np.concatenate([wq, np.zeros_like(wq)]), np.concatenate([wrep, np.zeros_like(wrep)])
                w, n_w, old = n_w, n_w + 1, -1
                wq[w] = q
            elif cost < nodes.cost[wrep[w]]:
                old = int(wrep[w])
            else:
                stats.pruned += 1
                continue
            new = nodes.add(q=q, x=traj[-1], cost=cost, length=nodes.length[node] + edge_length, parent=node,
                            depth=nodes.depth[node] + 1, steps=nodes.steps[node] + dur, action=u, duration=dur,
                            hist=self.history(hist, u, dur))
            nodes.children[node] += 1
            wrep[w] = new
            if inside.any():  # a solution
                stats.solutions += 1
                if cost < best:
                    best, best_node, elapsed = cost, new, time.perf_counter() - self.t0
                    if stats.iteration_to_first < 0:
                        stats.iteration_to_first, stats.time_to_first_s = it, elapsed
                    stats.best_cost_trace.append((it, elapsed, cost, float(nodes.length[new])))
            if old >= 0:  # the old representative leaves selection; it and its inactive leaf ancestors go
                nodes.selectable[old] = False
                while not nodes.selectable[old] and nodes.children[old] == 0 and nodes.parent[old] >= 0:
                    removed += 1  # (its row stays: a removed solution's path is still read from the rows)
                    old = int(nodes.parent[old])
                    nodes.children[old] -= 1
        stats.nodes, stats.pruned = nodes.n, stats.pruned + removed
        if best_node < 0:
            return o.ob.PlannerStatus(o.ob.PlannerStatus.TIMEOUT)
        chain = [best_node]
        while nodes.parent[chain[-1]] >= 0:
            chain.append(int(nodes.parent[chain[-1]]))
        path, chain = o.oc.PathControl(si), chain[::-1]
        for a, b in zip(chain, chain[1:], strict=False):
            self.write(sstate, nodes.q[a])
            rctrl[0], rctrl[1] = (float(v) for v in nodes.action[b])
            path.append(sstate, rctrl, float(nodes.duration[b]))
        self.write(sstate, nodes.q[best_node])
        path.append(sstate)
        self.ss.getProblemDefinition().addSolutionPath(path, False, 0.0, "SST")
        return o.ob.PlannerStatus(o.ob.PlannerStatus.EXACT_SOLUTION)

    def select(self, nodes: _Nodes, sample: np.ndarray) -> int:
        """Best-near: the cheapest selectable motion within the selection radius of ``sample``, else the nearest."""
        idx = np.flatnonzero(nodes.selectable[:nodes.n])
        d = np.linalg.norm(nodes.q[idx] - sample, axis=1)
        near = idx[d <= self.cfg.selection_radius]
        return int(near[np.argmin(nodes.cost[near])]) if len(near) else int(idx[np.argmin(d)])
