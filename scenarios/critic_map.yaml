# Paper Fig. 5: the H-CRITIC's predicted error over the x-y workspace for four action directions.
name: critic_map
description: Critic error heatmaps over the workspace (paper Fig. 5).
kind: critic_map
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
critics:
  samples: 20000
critic_map:
  critic: H-CRITIC
  cell_mm: 2.0
  min_visits: 3
profiles:
  quick:
    data:
      episodes: 64
      max_steps: 400
    critics:
      samples: 1500
      hyper_subsample: 300
    critic_map:
      cell_mm: 3.0
      min_visits: 2
  paper:
    data:
      episodes: 5200
      max_steps: 4000
    critics:
      samples: 100000
