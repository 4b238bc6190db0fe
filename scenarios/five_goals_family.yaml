# The five random goals of Table I and Fig. 7 (five_goals.yaml, extended here: its data, model and critic fractions,
# goal and obstacle draws, workspace and planner, on either hand) drawn afresh ten times instead of once, so the
# verdict is not one draw's. Layout l draws its five goals and their obstacles as five_goals.yaml draws its own,
# from its own seeded stream (planning/layouts.py); a draw is kept only when every goal is reachable from the
# start. Each layout's goals are goals of the run (problem.json names their layout), so their plans pair by seed
# across the variants as every goal's do.
name: five_goals_family
description: Five random goals with random obstacles, drawn afresh for ten layouts; STANDARD, H-CRITIC and the authors' arm.
kind: planning
extends: five_goals.yaml
planning:
  # The paper's Table I pair, and the authors' own arm: their critic (K = 3 raw neighbours, a GP per query), their
  # cost (path length + 10 x summed edge errors) and their 10-30-step edges, paired by seed with the rest.
  variants:
    - STANDARD
    - H-CRITIC
    - {name: H-CRITIC-A, cost: {name: length_plus_critic, multiplier: 10}, critic: H-CRITIC-A,
       planner: {duration: [10, 30]}}
  # 10 layouts x 5 goals x 2 plan seeds = 100 pairs per arm against STANDARD, the layouts as clusters.
  seeds: 2
  family:
    layouts: 10
    seed: 0
    max_tries: 200
profiles:
  quick:
    # For tests and a first look: two draws of five_goals.yaml's three quick goals, one plan seed each.
    planning:
      seeds: 1
      rollouts: 3
      family: {layouts: 2}
  paper:
    planning:
      seeds: 4
