# Issue #11's cost ablation on the paper's five random goals (the file below: same hand, 1 % model data, goals,
# obstacles, planner and 4,000 iterations for every arm): the paper's moving average of the H-CRITIC's predicted
# edge errors, the repaired H-CRITIC-R's, and four other uses of the H-CRITIC (planning/costs.py), against
# STANDARD. Four plans per goal and arm: 20 plan pairs per arm, each plan rolled out 10 times.
extends: five_goals.yaml
name: five_goals_ablation
description: Costs x critics on the five random goals, 20 plans per arm (issue 11's cost ablation).
planning:
  variants:
    - STANDARD
    - H-CRITIC                                  # the paper's: moving average of the edge errors
    - H-CRITIC-R                                # the repaired critic's moving average
    - {name: H-CRITIC-DW, cost: {name: duration_weighted}, critic: H-CRITIC}
    - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
    - {name: H-CRITIC-AVG+LEN, cost: {name: average_plus_length, weight_per_mm: 0.02}, critic: H-CRITIC}
    - {name: H-CRITIC-RISK, cost: {name: risk_aware_length, kappa: 2.0}, critic: H-CRITIC}
  seeds: 4
profiles:
  quick:
    planning:
      variants:
        - STANDARD
        - H-CRITIC
        - {name: H-CRITIC-SUM, cost: {name: accumulated}, critic: H-CRITIC}
      seeds: 1
  paper:
    planning:
      seeds: 8
