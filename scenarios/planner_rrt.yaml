# Issue #14's planner comparison: OMPL's own RRT (control) on the same learned model, validity checks, problem,
# seeds and 10 s budget as cost_ablation_walltime.yaml's tree arms. RRT stops at its first solution and never
# optimizes, so a cost changes nothing in its search: one arm, path length (its plan is costed afterwards).
extends: cost_ablation_walltime.yaml
name: planner_rrt
description: OMPL RRT on the horseshoe at the tree planner's 10 s budget (issue 14).
planning:
  variants: [STANDARD]
  planner:
    name: ompl-rrt
profiles:
  quick:
    planning:
      variants: [STANDARD]
      seeds: 2
