# Issue #11's cost ablation on the horseshoe problem (the file below: same hand, data, goal, obstacles, planner
# and 4,000 iterations for every arm): the paper's moving average of the H-CRITIC's predicted edge errors
# against four other uses of the same critic (planning/costs.py), and STANDARD, 20 plans per arm (each rolled
# out 10 times): enough to see a 30-point difference from STANDARD at the rollouts' intra-plan correlation.
extends: horseshoe.yaml
name: cost_ablation
description: Costs x the H-CRITIC on the horseshoe, 20 plans per arm (issue 11's cost ablation).
planning:
  variants:
    - STANDARD
    - H-CRITIC                                  # the paper's: moving average of the edge errors
    - {name: H-CRITIC-DW, cost: {name: duration_weighted}, critic: H-CRITIC}
    - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
    - {name: H-CRITIC-AVG+LEN, cost: {name: average_plus_length, weight_per_mm: 0.02}, critic: H-CRITIC}
    - {name: H-CRITIC-RISK, cost: {name: risk_aware_length, kappa: 2.0}, critic: H-CRITIC}
  seeds: 20
profiles:
  quick:
    planning:
      variants:
        - STANDARD
        - H-CRITIC
        - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
        - {name: H-CRITIC-RISK, cost: {name: risk_aware_length, kappa: 2.0}, critic: H-CRITIC}
      seeds: 2
  paper:
    planning:
      seeds: 40
