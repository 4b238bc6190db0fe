# The paper's Table I and Fig. 7: five random goals in the workspace, each with random obstacles;
# STANDARD against H-CRITIC. To make the model's errors larger, as the paper does, the transition model
# is trained on only 1 % of H_model and the critic on 20 % of H_critic. Each variant plans four times per
# goal (the paper: twice), each plan rolled out 10 times.
name: five_goals
description: Five random goals with random obstacles, 1 % model data (paper Table I, Fig. 7).
kind: planning
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
models:
  data_fraction: 0.01
critics:
  data_fraction: 0.2
planning:
  variants: [STANDARD, H-CRITIC]
  # The paper planned twice per goal; four plans per goal and variant give the intervals something to count.
  seeds: 4
  rollouts: 10
  # Goals drawn from the workspace estimate (their whole disc inside it), at least 15 mm from the grasp
  # and apart from each other; six 2 mm discs per goal anywhere in the workspace but off the goal region.
  # Radii in the authors' 5.5 : 8 mm ratio, scaled to the padded hand's ~58 x 44 mm workspace.
  random_goals:
    count: 5
    obstacles: 6
    obstacle_radius: 2.0
    min_start_distance_mm: 15.0
    radius: 2.75
    success_radius: 4.0
  # The model's median open-loop error over a plan (see horseshoe.yaml).
  clearance_mm: 1.5
  workspace: {cell_mm: 1.0, min_visits: 20}
  planner:
    iterations: 4000
hands:
  rigid-palm:
    # The first hand's ~32 x 18 mm workspace: 1 mm discs, goals 8 mm from the grasp.
    planning:
      random_goals:
        obstacle_radius: 1.0
        min_start_distance_mm: 8.0
        radius: 2.5
        success_radius: 4.0
      clearance_mm: 0.5
profiles:
  quick:
    data:
      episodes: 64
      max_steps: 400
    # 1 % of the quick profile's 25 H_model episodes would be a single short episode.
    models:
      data_fraction: 0.1
    critics:
      data_fraction: 0.5
      samples: 1500
      hyper_subsample: 300
    planning:
      seeds: 1
      rollouts: 5
      random_goals: {count: 3}
      workspace: {cell_mm: 2.0, min_visits: 3}
      planner:
        iterations: 1500
  paper:
    data:
      episodes: 5200
      max_steps: 4000
    critics:
      samples: 100000
    planning:
      seeds: 8
      planner:
        iterations: 20000
