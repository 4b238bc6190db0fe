# OMPL's SST (ported) on planners_five_goals.yaml's problems, seeds, costs and 10 s budget (issue 14).
extends: planners_five_goals.yaml
name: planners_five_goals_sst
description: OMPL SST on the five goals at 10 s per plan, STANDARD and H-CRITIC-SUM (issue 14).
planning:
  planner:
    name: ompl-sst
