# Issue #11: one distribution of action durations. The paper's data hold each random action 5-30 steps, but its
# planner (and ours by default) holds candidates 1-10 steps and Algorithm 1 draws n from 1-20, so critics are
# asked about edges shorter than most of what they learnt from, and 40 % of Algorithm 1's windows hold an action
# change their query (x, u, n) does not carry. Here all three use the data's hold distribution, 5-30 steps
# (data.policy.hold_steps; the 5 % long holds of 30-150 steps are left to the data), and Algorithm 1 keeps only
# windows whose action is held for all n steps -- what every planner query is. Same horseshoe, seeds and budget.
extends: horseshoe.yaml
name: duration_match
description: Horseshoe with data holds, critic windows and planner candidates all held 5-30 steps (issue 11).
critics:
  n_range: [5, 30]
  windows: held
planning:
  variants: [STANDARD, CRITIC, H-CRITIC, H-CRITIC-R]
  seeds: 20
  planner:
    duration: [5, 30]
profiles:
  quick:
    planning:
      variants: [STANDARD, H-CRITIC]
      seeds: 2
