# The paper's Fig. 4 benchmark: a goal inside a horseshoe obstacle. Until the planner and runner
# exist this file holds the hand and data sections that every stage downstream is built on.
name: horseshoe
description: Goal region inside a horseshoe obstacle (paper Fig. 4).
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
profiles:
  quick:
    data:
      episodes: 64
      max_steps: 400
  paper:
    # The paper's simulated data: 1,631,225 transitions over 719 episodes (2,269 steps each on
    # average). Our hand's random episodes end sooner (~320 steps at the default cap), so this profile
    # matches the transition count instead: ~5,200 episodes. For Ray.
    data:
      episodes: 5200
      max_steps: 4000
