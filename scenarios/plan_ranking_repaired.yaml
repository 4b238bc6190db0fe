# The plan-ranking study (plan_ranking.yaml: the same 60 STANDARD plans and rollouts) scored by the repaired
# history critic beside CRITIC, its closest peer in calibration.
extends: plan_ranking.yaml
name: plan_ranking_repaired
description: The 60 STANDARD plans of plan_ranking scored by H-CRITIC-R and CRITIC (issue 11).
ranking:
  critics: [CRITIC, H-CRITIC-R]
