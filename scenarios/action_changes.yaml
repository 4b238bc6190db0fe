# Paper Fig. 2b: the transition model's open-loop error against the number of action changes in the
# past and future segments of Algorithm 1's samples.
name: action_changes
description: Model error vs number of action changes (paper Fig. 2b).
kind: action_changes
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
critics:
  samples: 20000
profiles:
  quick:
    data:
      episodes: 64
      max_steps: 400
    critics:
      samples: 1500
  paper:
    data:
      episodes: 5200
      max_steps: 4000
    critics:
      samples: 100000
