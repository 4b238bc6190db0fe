# Issue #14's planner comparison: OMPL's SST (ompl-sst: OMPL's algorithm ported onto OMPL's samplers and
# propagateWhileValid, since the 2.0.1 bindings cannot construct control.SST) on the same learned model,
# validity checks, problem, seeds and 10 s wall-time budget per plan as the tree planner's arms of
# cost_ablation_walltime.yaml (`bench-critic compare` puts them side by side). Two costs: path length, and the
# H-CRITIC's accumulated predicted error (additive, so SST's pruning keeps its guarantee).
extends: cost_ablation_walltime.yaml
name: planner_sst
description: OMPL SST on the horseshoe at the tree planner's 10 s budget, STANDARD and H-CRITIC-SUM (issue 14).
planning:
  variants:
    - STANDARD
    - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
  planner:
    name: ompl-sst
profiles:
  quick:
    planning:
      variants: [STANDARD]
      seeds: 2
