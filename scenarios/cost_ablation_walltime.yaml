# The cost ablation (cost_ablation.yaml: same problem, arms, seeds and rollouts) at an equal wall-time budget
# instead of equal iterations: 10 s of planning per plan on one core (about 6,000 iterations for STANDARD,
# 3,000-3,500 for the critic costs, which pay a critic query per edge). Wall-clock limits make plans depend on
# the machine's speed, so this result reproduces only up to timing.
extends: cost_ablation.yaml
name: cost_ablation_walltime
description: The cost ablation at an equal 10 s planning budget per plan (issue 11).
planning:
  planner:
    iterations: 100000
    time_limit_s: 10.0
profiles:
  quick:
    planning:
      planner:
        iterations: 100000
        time_limit_s: 2.0
