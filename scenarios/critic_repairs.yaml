# Issue #11's critic repairs measured on held-out data: the paper's H-CRITIC against each repair alone (H-CRITIC+KNN,
# H-CRITIC+INIT, H-CRITIC+FUT) and all of them together, H-CRITIC-R (neighbours in
# the kernel's metric, block-wise lengthscale start, future-only target; critics/local_gp.py), beside every
# other registered critic, on the critic sweep's data and samples (the file below) at the full fraction.
extends: critic_data_sweep.yaml
name: critic_repairs
description: The H-CRITIC's repairs, each alone and all together, against the paper's H-CRITIC on held-out samples (issue 11).
critic_sweep:
  fractions: [1.0]
  seeds: 2
  critics: [CRITIC, H-CRITIC, H-CRITIC+KNN, H-CRITIC+INIT, H-CRITIC+FUT, H-CRITIC-R]
