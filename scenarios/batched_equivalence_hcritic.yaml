# Is batched expansion (planning.planner.nodes_per_iteration, B) the same planner as B = 1 for a study's purposes?
# H-CRITIC at B = 1, 8 and 32 on the horseshoe family's first four layouts (horseshoe_family.yaml, drawn
# identically: a layout's draw depends only on its index), 10 plan seeds each: 40 plan pairs per B against B = 1,
# each B with the same budget of 4,000 node expansions (B = 8 is 500 rounds), so the batched plans cost less time.
# The family verdict's TOST runs at +/- 5 points of rollout success; the report also gives the
# planned path length relative to B = 1 (the criterion there: within +/- 5 %) and the planning-time ratio.
# batched_equivalence_standard.yaml is the same for STANDARD.
name: batched_equivalence_hcritic
description: H-CRITIC with batched expansion (B = 8, 32) against B = 1 on four horseshoe layouts, 40 pairs each.
kind: planning
extends: horseshoe_family.yaml
planning:
  variants:
    - H-CRITIC
    - {name: H-CRITIC-B8, cost: {name: moving_average}, critic: H-CRITIC, planner: {nodes_per_iteration: 8}}
    - {name: H-CRITIC-B32, cost: {name: moving_average}, critic: H-CRITIC, planner: {nodes_per_iteration: 32}}
  seeds: 10
  rollouts: 10
  family:
    layouts: 4
    margin_pts: 5
profiles:
  quick:
    # For tests and a first look: two layouts, one plan seed, three rollouts (horseshoe.yaml's quick data).
    planning:
      variants:
        - H-CRITIC
        - {name: H-CRITIC-B8, cost: {name: moving_average}, critic: H-CRITIC, planner: {nodes_per_iteration: 8}}
      seeds: 1
      rollouts: 3
      family: {layouts: 2}
