# Paper Fig. 2a: the transition model's error against the fraction of H_model it trains on.
# The data are the shared hand's random-action episodes (the same as horseshoe's at each profile).
name: model_data_sweep
description: Transition-model error vs training-data fraction (paper Fig. 2a).
kind: model_data_sweep
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
model_sweep:
  fractions: [0.01, 0.02, 0.05, 0.1, 0.25, 0.4, 0.6, 0.8, 1.0]
  seeds: 3
  horizons: [1, 5, 10, 20, 40]
  windows: 500
profiles:
  quick:
    data:
      episodes: 64
      max_steps: 400
    model_sweep:
      fractions: [0.25, 1.0]
      seeds: 2
      horizons: [1, 10, 20]
      windows: 100
  paper:
    data:
      episodes: 5200
      max_steps: 4000
