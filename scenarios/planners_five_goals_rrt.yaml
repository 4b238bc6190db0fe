# OMPL's RRT on planners_five_goals.yaml's problems, seeds and 10 s budget; RRT does not optimize, so one arm.
extends: planners_five_goals.yaml
name: planners_five_goals_rrt
description: OMPL RRT on the five goals at 10 s per plan (issue 14).
planning:
  variants: [STANDARD]
  planner:
    name: ompl-rrt
