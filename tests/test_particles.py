"""The particle (belief-space) planner: on a noisy toy with a known answer, where a narrow slot is the shortest
way and a wide detour the safe one, and on the simulated hand's learned model."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from bench_critic.planning.geometry import Polygon
from bench_critic.planning.interfaces import ParticleConfig, make_cost, make_planner
from bench_critic.planning.particles import ParticlePlanner, success_share
from bench_critic.planning.planner import Planner, TreePlannerConfig
from bench_critic.planning.problem import Problem, Workspace

NOISE = 0.2  # mm per step: the model's own spread (its "dropout passes")


class NoisyIntegrator:
    """The model: x_{t+1} = x_t + u_t; its passes add N(0, NOISE^2) per step and axis (the toy's dropout)."""

    def rollout(self, start_states, actions):
        s0 = np.asarray(start_states, float)[:, None, :]
        return np.concatenate([s0, s0 + np.cumsum(np.asarray(actions), axis=1)], axis=1)

    def mc_rollout(self, start_states, actions, passes, seed):
        a = np.asarray(actions, float)
        noise = np.random.default_rng(seed).normal(0.0, NOISE, (passes, *a.shape))
        s0 = np.asarray(start_states, float)[None, :, None, :]
        steps = np.cumsum(a[None] + noise, axis=2)
        return np.concatenate([np.broadcast_to(s0, (passes, *s0.shape[1:])), s0 + steps], axis=2)


# Two walls with a 3 mm slot between them on the straight line from start to goal (valid: |y| <= 1 with the
# 0.5 mm clearance) and open space beyond |y| = 14: the slot is the shortest way, the detour the safe one.
WALLS = [Polygon([(-1.0, 1.5), (1.0, 1.5), (1.0, 14.0), (-1.0, 14.0)]),
         Polygon([(-1.0, -14.0), (1.0, -14.0), (1.0, -1.5), (-1.0, -1.5)])]
SLOT = Problem(start=np.array([-20.0, 0.0]), goal_center=np.array([20.0, 0.0]), goal_radius=3.0, obstacles=WALLS,
               workspace=Workspace.box((-30, -30), (30, 30)), clearance_mm=0.5)


def plan(particles: ParticleConfig | None, seed: int = 0, iterations: int = 3000):
    config = TreePlannerConfig(iterations=iterations, particles=particles)
    return make_planner(config, SLOT, NoisyIntegrator(), make_cost("path_length")).solve(seed)


def collision_rate(actions: np.ndarray, runs: int = 400, seed: int = 7) -> float:
    """Monte Carlo executions of ``actions`` on the noisy system: the share that leaves the valid positions."""
    traj = NoisyIntegrator().mc_rollout(SLOT.start[None], actions[None], runs, seed)[:, 0]
    valid = SLOT.valid_positions(traj.reshape(-1, 2)).reshape(runs, -1)
    return float((~valid.all(axis=1)).mean())


def through_slot(states: np.ndarray) -> bool:
    near = np.abs(states[:, 0]) <= 1.0
    return bool(near.any() and (np.abs(states[near, 1]) < 14.0).all())


@pytest.mark.parametrize("seed", [0, 1])
def test_the_mean_planner_threads_the_slot_and_the_particle_planner_takes_the_detour(seed):
    lone = plan(None, seed)
    assert lone.solved and through_slot(lone.states)
    assert lone.particles is None
    safe = plan(ParticleConfig(), seed)
    assert safe.solved and not through_slot(safe.states), safe.states[np.abs(safe.states[:, 0]) <= 1.0]
    assert safe.path_length_mm > lone.path_length_mm + 5.0  # the detour is longer, by construction
    # Executed on the noisy system, the particle plan keeps its promised probability of no collision; the mean
    # plan, valid on the mean prediction, collides in most executions.
    assert collision_rate(safe.actions) <= 0.15
    assert collision_rate(lone.actions) >= 0.3
    # Its particles: one set per segment end, the first the start; at the end the promised share is in the disc.
    assert safe.particles.shape == (len(safe.segment_actions) + 1, 100, 2)
    np.testing.assert_array_equal(safe.particles[0], np.repeat(SLOT.start[None], 100, axis=0))
    assert success_share(safe, SLOT) >= 0.45
    alive = np.isfinite(safe.particles[:, :, 0]).mean(axis=1)
    assert alive[-1] >= 0.94 and (np.diff(alive) <= 0).all()  # a dead particle stays dead


def test_with_both_thresholds_at_zero_it_is_the_tree_planner_draw_for_draw():
    lone = plan(None, 3, 1500)
    same = plan(ParticleConfig(min_no_collision=0.0, min_success=0.0), 3, 1500)
    np.testing.assert_array_equal(same.actions, lone.actions)
    np.testing.assert_array_equal(same.states, lone.states)
    assert same.stats.nodes == lone.stats.nodes and same.particles is not None


def test_same_seed_same_plan_and_particles():
    a, b = plan(ParticleConfig(count=40), 5, 1500), plan(ParticleConfig(count=40), 5, 1500)
    np.testing.assert_array_equal(a.actions, b.actions)
    np.testing.assert_array_equal(a.particles, b.particles)
    c = plan(ParticleConfig(count=40), 6, 1500)
    assert not np.array_equal(a.actions, c.actions)


def test_settings_are_validated_and_left_out_when_off():
    assert "particles" not in TreePlannerConfig().model_dump()
    on = TreePlannerConfig(particles={"count": 50})
    assert on.model_dump()["particles"] == {"count": 50, "min_no_collision": 0.94, "min_success": 0.45,
                                            "spread": "dropout"}
    assert isinstance(make_planner(on, SLOT, NoisyIntegrator(), make_cost("path_length")), ParticlePlanner)
    assert type(make_planner(TreePlannerConfig(), SLOT, NoisyIntegrator(), make_cost("path_length"))) is Planner
    with pytest.raises(ValueError, match="ParticlePlanner"):  # the mean planner would silently ignore them
        Planner(SLOT, NoisyIntegrator(), make_cost("path_length"), on)
    for bad in ({"count": 0}, {"min_success": 1.5}, {"spread": "bootstrap"}, {"particles": 3}):
        with pytest.raises(ValidationError):
            TreePlannerConfig(particles=bad)
    with pytest.raises(ValueError, match="ensemble"):  # a single model has no members to spread over
        ParticlePlanner(SLOT, NoisyIntegrator(), make_cost("path_length"),
                        TreePlannerConfig(particles={"spread": "ensemble"}))

    class MeanOnly:
        def rollout(self, start_states, actions):
            return NoisyIntegrator().rollout(start_states, actions)

    with pytest.raises(ValueError, match="dropout"):
        ParticlePlanner(SLOT, MeanOnly(), make_cost("path_length"), TreePlannerConfig(particles={}))


def test_on_the_hand_the_particles_follow_the_learned_models_dropout(quick_model, quick_data):
    from bench_critic.experiments.planning import start_and_loads

    ds = quick_data[0]
    start, loads = start_and_loads(ds)
    ws = Workspace.from_positions(ds.table[["x_mm", "y_mm"]].to_numpy(), 2.0, 3)
    problem = Problem(start=start, goal_center=start[:2] + [0.0, 4.0], goal_radius=2.0, obstacles=[], workspace=ws,
                      load_range=loads)
    config = TreePlannerConfig(iterations=600, particles={"count": 50})
    result = make_planner(config, problem, quick_model, make_cost("path_length")).solve(0)
    assert result.solved, result.stats.summary()
    assert result.particles.shape == (len(result.segment_actions) + 1, 50, len(start))
    assert success_share(result, problem) >= 0.45
    ends = result.particles[1:]
    spread = np.nanstd(ends[..., :2], axis=1).max(axis=1)
    assert (spread > 0).all() and spread[-1] < 10.0  # dropout spreads the particles, a few mm at most
    # The particles scatter about the mean prediction at each segment's end.
    seg_end = np.cumsum(result.segment_durations)
    assert np.nanmean(np.linalg.norm(np.nanmean(ends[..., :2], axis=1) - result.states[seg_end, :2], axis=1)) < 3.0
