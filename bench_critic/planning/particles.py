"""The tree planner over particles: a belief-space variant in the spirit of the authors' robust planner (the
paper's reference [14]), whose STANDARD came from propagating 100 particles and keeping the probabilities of no
collision and of success above thresholds (0.94 and 0.45 in their launch script).

Turned on by ``planner.particles`` (:class:`~bench_critic.planning.interfaces.ParticleConfig`; a variant may turn
it on for its plans alone: ``planner: {particles: {count: 100}}``). The search is the tree planner's
(planning/planner.py: the same selection, candidates, nominal validity, costs and branch and bound) and every node
also carries ``count`` particles, the states the model's own spread says the hand may be in there:

- the root's particles are copies of the start;
- a candidate edge that is valid on the model's mean prediction is, when the search picks it, propagated from its node's
  particles (the picks of a round together), each particle through the model with its own noise (``spread = dropout``:
  one dropout mask per particle and step, the MC-dropout rollout; ``ensemble``: particle ``i`` follows member ``i mod
  M``), its action held for the candidate's duration;
- a particle dies at its first invalid step (outside the workspace, within the clearance of an obstacle, or the
  failure classifier at or above its threshold) and stays dead down the branch; the edge is rejected (an invalid
  candidate: the node's next best candidate is tried instead) when the share of the ``count`` particles alive at
  its end falls below ``min_no_collision``;
- a new node whose mean prediction is inside the goal disc is a solution only when the share of the ``count``
  particles alive and inside the disc at its end reaches ``min_success``; otherwise it stays in the tree and may be
  extended (its particles may still gather).

The plan is the mean prediction along the chosen branch, as every planner's (open-loop execution plays its
actions; tracking compares with its states), and carries its particles at each segment's end (``Plan.particles``,
NaN where dead). The particles' noise comes from a stream of the plan's seed of its own, so the search's draws
are the tree planner's: with both thresholds at 0 the particle planner returns the tree planner's plan, draw for
draw (tested).
"""

from __future__ import annotations

from collections.abc import Generator

import numpy as np

from bench_critic.planning.interfaces import PLANNERS
from bench_critic.planning.planner import Plan, Planner, PlanStats, TreePlannerConfig
from bench_critic.planning.tree_batch import Call, Candidates, Tree

_PARTICLE_STREAM = 0x9A27  # the spawn key that separates the particles' noise from the search's draws


@PLANNERS.register("tree", config=TreePlannerConfig,
                   summary="anytime best-near tree search in the spirit of DIRT (this package)")
def tree_planner(problem, dynamics, cost, config: TreePlannerConfig, classifier=None) -> Planner:
    """The tree planner, over particles when ``config.particles`` is set."""
    kind = Planner if config.particles is None else ParticlePlanner
    return kind(problem, dynamics, cost, config, classifier)


class ParticlePlanner(Planner):
    """The tree planner whose nodes carry particles (module docstring)."""

    def __init__(self, problem, dynamics, cost, config, classifier=None):
        if config.particles is None:
            raise ValueError("ParticlePlanner needs planner.particles (its settings)")
        self.particle_config = pc = config.particles
        super().__init__(problem, dynamics, cost, config, classifier)
        if pc.spread == "dropout" and not hasattr(dynamics, "mc_rollout"):
            raise ValueError("planner.particles.spread: 'dropout' needs a model with dropout passes (mc_rollout)")
        if pc.spread == "ensemble" and getattr(dynamics, "members", 1) < 2:
            raise ValueError("planner.particles.spread: 'ensemble' needs an ensemble model (models.transition."
                             f"members >= 2; this one has {getattr(dynamics, 'members', 1)})")
        self._nodes: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # node -> (particles (N, D), alive (N,))
        self._pending: dict[tuple[int, int], tuple[np.ndarray, np.ndarray, float]] = {}
        self._noise = np.random.default_rng(0)

    def search(self, seed, iterations=None, time_limit_s=None, warm=None) -> Generator[Call, object, Plan]:
        ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
        self._noise = np.random.default_rng(np.random.SeedSequence(ss.entropy,
                                                                   spawn_key=(*ss.spawn_key, _PARTICLE_STREAM)))
        n = self.particle_config.count
        self._nodes = {0: (np.repeat(self.problem.start[None], n, axis=0), np.ones(n, dtype=bool))}
        self._pending = {}
        try:
            return (yield from super().search(seed, iterations, time_limit_s, warm))
        finally:
            self._pending = {}

    # ------------------------------------------------------------------ particles
    def spread(self, starts: np.ndarray, actions: np.ndarray, steps: int) -> np.ndarray:
        """Each particle ``starts[r]`` (R, D) holding ``actions[r]`` for ``steps`` steps with the model's noise:
        (R, steps + 1, D)."""
        held = np.repeat(actions[:, None, :], steps, axis=1)
        if self.particle_config.spread == "dropout":
            seed = int(self._noise.integers(2**31 - 1))
            return self.dynamics.mc_rollout(starts, held, passes=1, seed=seed)[0]
        members = self.dynamics.rollout_members(starts, held)  # (M, R, steps + 1, D)
        which = np.arange(len(starts)) % self.particle_config.count % len(members)
        return members[which, np.arange(len(starts))]

    def _extend(self, tree: Tree, index, cands: dict[int, Candidates], picks: list[tuple[int, int, int]],
                done: int, search, stats: PlanStats, t0: float):
        """The tree planner's extension of the picks whose particles keep ``min_no_collision``: a pick whose
        particles do not is an invalid candidate, and its node's next best candidate is tried in its place (as if
        the candidate had failed the mean prediction's checks). Particles are propagated for the picks only, all
        of a round's together: the candidates never picked cost nothing."""
        accepted, trying = [], list(picks)
        while trying:
            keep = self._keep(tree, [(node, k) for _, node, k in trying], cands, stats)
            accepted += [pick for pick, ok in zip(trying, keep, strict=True) if ok]
            trying = [(slot, node, cands[node].order.pop()) for (slot, node, _), ok in zip(trying, keep, strict=True)
                      if not ok and cands[node].order]
        if accepted:
            yield from super()._extend(tree, index, cands, sorted(accepted), done, search, stats, t0)

    def _keep(self, tree: Tree, picks: list[tuple[int, int]], cands: dict[int, Candidates],
              stats: PlanStats) -> list[bool]:
        """Propagate the particles of each picked (node, candidate) in one batch; whether each keeps enough alive
        (the kept ones' particles wait in ``_pending`` for their node)."""
        pc, n = self.particle_config, self.particle_config.count
        ends_at = np.array([int(cands[node].durations[k]) for node, k in picks])
        d = int(ends_at.max())
        starts = np.concatenate([self._nodes[node][0] for node, _ in picks])  # (P * N, D)
        actions = np.repeat(np.stack([cands[node].actions[k] for node, k in picks]), n, axis=0)
        traj = self.spread(starts, actions, d)
        stats.model_calls += d
        stats.model_transitions += len(starts) * d
        within = np.repeat(np.arange(1, d + 1)[None, :] <= ends_at[:, None], n, axis=0)  # (P * N, d)
        ok = ~within
        ok[within] = self._valid_positions(traj[:, 1:, :2][within])
        if self.classifier is not None:
            prob = self.classifier.prob(traj[:, :-1].reshape(len(starts) * d, -1), np.repeat(actions, d, axis=0))
            stats.classifier_calls += 1
            ok &= (prob.reshape(len(starts), d) < self.problem.failure_threshold) | ~within
        alive = np.concatenate([self._nodes[node][1] for node, _ in picks]) & ok.all(axis=1)
        ends = traj[np.arange(len(starts)), np.repeat(ends_at, n)]
        inside = alive & self.problem.in_goal(ends[:, :2])
        keep = []
        for i, pick in enumerate(picks):
            rows = slice(i * n, (i + 1) * n)
            keep.append(bool(alive[rows].mean() >= pc.min_no_collision))
            if keep[-1]:
                self._pending[pick] = (ends[rows], alive[rows], float(inside[rows].mean()))
        stats.invalid_candidates += keep.count(False)
        return keep

    def _reached(self, child: int, node: int, k: int, gap: float) -> bool:
        particles, alive, success = self._pending.pop((node, k))
        self._nodes[child] = (particles, alive)
        return gap <= 0.0 and success >= self.particle_config.min_success

    def _extract(self, tree: Tree, node: int, stats: PlanStats) -> Plan:
        plan = super()._extract(tree, node, stats)
        if plan.solved:
            chain = [node]
            while chain[-1] > 0:
                chain.append(int(tree.parent[chain[-1]]))
            sets = []
            for i in reversed(chain):
                particles, alive = self._nodes[i]
                sets.append(np.where(alive[:, None], particles, np.nan))
            plan.particles = np.stack(sets)
        return plan


def success_share(plan: Plan, problem) -> float:
    """The share of a particle plan's particles alive and inside the goal disc at its end (NaN without particles)."""
    if plan.particles is None or not len(plan.particles):
        return float("nan")
    end = plan.particles[-1]
    alive = np.isfinite(end).all(axis=1)
    return float((alive & problem.in_goal(np.nan_to_num(end[:, :2], nan=np.inf))).mean())
