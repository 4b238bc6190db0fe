# Issue #11's five-goals cost ablation (the file below) at an equal wall-time budget instead of equal iterations:
# 10 s of planning per plan for every arm (as cost_ablation_walltime.yaml on the horseshoe). Wall-clock limits
# make plans depend on the machine's speed and load: run it on a quiet machine.
extends: five_goals_ablation.yaml
name: five_goals_ablation_walltime
description: The five-goals cost ablation at an equal 10 s planning budget per plan (issue 11).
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
