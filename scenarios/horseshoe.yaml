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
      episodes: 24
      max_steps: 300
  paper:
    # The paper's simulated data: 1,631,225 transitions over 719 episodes (for Ray).
    data:
      episodes: 719
      max_steps: 4000
