# The horseshoe of Fig. 4 (horseshoe.yaml, extended here: its data, goal, horseshoe, workspace, clearance and
# planner, on either hand) posed at ten seeded layouts across the workspace instead of one, so the verdict is not
# one layout's. Each layout rotates the goal and its horseshoe together about the goal's centre and moves them
# to a point drawn from the workspace estimate (planning/layouts.py): the goal keeps its place in the horseshoe.
# A layout is kept only when the horseshoe and the goal's success disc lie inside the workspace estimate, the goal
# is reachable from the start, and the mouth rule of the shipped layout holds. Each layout is one more goal of
# the run (problem.json names its layout), so its plans pair by seed across the variants as every goal's do.
name: horseshoe_family
description: The Fig. 4 horseshoe at ten seeded positions and orientations; STANDARD, CRITIC, H-CRITIC and the authors' arm.
kind: planning
extends: horseshoe.yaml
planning:
  # The paper's three, and the authors' own arm: their critic (K = 3 raw neighbours, a GP per query), their cost
  # (path length + 10 x summed edge errors) and their 10-30-step edges, paired by seed with the rest.
  variants:
    - STANDARD
    - CRITIC
    - H-CRITIC
    - {name: H-CRITIC-A, cost: {name: length_plus_critic, multiplier: 10}, critic: H-CRITIC-A,
       planner: {duration: [10, 30]}}
  # 10 layouts x 20 plan seeds = 200 pairs per arm against STANDARD (horseshoe.yaml's 20 pairs gave 80 % power
  # against about +/-35 points; the layouts are the clusters, see reports/family.py).
  seeds: 20
  rollouts: 10
  family:
    layouts: 10
    seed: 0
    rotation_deg: [-180, 180]
    # The mouth rule: the shipped mouth (100 degrees wide) opens 101 degrees from the bearing to the start, so the
    # straight line from the grasp runs into the wall (the rigid palm's 80-degree mouth: 76 degrees). Every layout
    # keeps the start at least 70 degrees from its mouth's axis -- outside the mouth, as the shipped ones.
    mouth_offset_deg: [70, 180]
    max_tries: 4000
profiles:
  quick:
    # For tests and a first look: three layouts, one plan seed, three rollouts (horseshoe.yaml's quick data).
    planning:
      variants:
        - STANDARD
        - H-CRITIC
        - {name: H-CRITIC-A, cost: {name: length_plus_critic, multiplier: 10}, critic: H-CRITIC-A,
           planner: {duration: [10, 30]}}
      seeds: 1
      rollouts: 3
      family: {layouts: 3}
