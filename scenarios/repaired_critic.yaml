# The repaired history critic (H-CRITIC-R: neighbours in the kernel's metric, block-wise lengthscale start,
# future-only target; scenarios/critic_repairs.yaml measures its calibration) planning on the cost ablation's
# horseshoe problem: STANDARD, the paper's moving average and the length-penalized average on it, 20 plans per
# arm, the same seeds as the ablation (so STANDARD's plans and rollouts are the ablation's).
extends: cost_ablation.yaml
name: repaired_critic
description: The repaired H-CRITIC planning on the horseshoe, 20 plans per arm (issue 11).
planning:
  variants:
    - STANDARD
    - H-CRITIC-R
    - {name: H-CRITIC-R-AVG+LEN, cost: {name: average_plus_length, weight_per_mm: 0.02}, critic: H-CRITIC-R}
profiles:
  quick:
    planning:
      variants: [STANDARD, H-CRITIC-R]
