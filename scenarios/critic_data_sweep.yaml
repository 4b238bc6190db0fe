# Paper Fig. 3: critic prediction error against the fraction of critic data, and the calibration
# table of every critic (baselines included).
name: critic_data_sweep
description: Critic error vs critic-data fraction (paper Fig. 3) and calibration of every critic.
kind: critic_data_sweep
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
critics:
  samples: 20000
# Sized for this 2-core machine: the first default (7 fractions x 3 seeds) ran over 40 minutes
# without finishing; 4 fractions x 2 seeds is what a default run affords here (the paper profile is
# the place for more).
critic_sweep:
  fractions: [0.1, 0.25, 0.5, 1.0]
  seeds: 2
  # Swept over the fractions: the data-driven critics (default: every registered critic); the calibration
  # table at the full fraction covers every registered critic, baselines included.
  critics: [CRITIC, H-CRITIC, EXACT-GP]
profiles:
  quick:
    data:
      episodes: 64
      max_steps: 400
    critics:
      samples: 1500
      hyper_subsample: 300
      exact_gp_points: 300
    models:
      ensemble: {members: 3}
      mc_dropout: {passes: 8}
    critic_sweep:
      fractions: [0.3, 1.0]
      seeds: 2
  paper:
    data:
      episodes: 5200
      max_steps: 4000
    critics:
      samples: 100000
    critic_sweep:
      fractions: [0.05, 0.1, 0.2, 0.4, 0.6, 0.8, 1.0]
      seeds: 3
