# Issue #14's planner comparison on the five random goals (five_goals.yaml: 1 % model data): the tree planner at a
# 10 s wall-time budget per plan, STANDARD and the H-CRITIC's accumulated error, 4 plans per goal (20 per arm);
# planners_five_goals_sst.yaml and planners_five_goals_rrt.yaml run OMPL's planners on the same problems, seeds
# and budget (`bench-critic compare` puts them side by side). Wall-clock limits: run on a quiet machine.
extends: five_goals.yaml
name: planners_five_goals
description: Tree planner on the five goals at 10 s per plan, STANDARD and H-CRITIC-SUM (issue 14).
planning:
  variants:
    - STANDARD
    - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
  planner:
    iterations: 100000
    time_limit_s: 10.0
profiles:
  quick:
    planning:
      variants: [STANDARD]
      planner:
        iterations: 100000
        time_limit_s: 2.0
