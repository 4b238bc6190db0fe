# Feedback against open loop on the Fig. 4 horseshoe: every critic arm planned once per seed and executed both ways
# in one run -- open loop (the paper's) and replanning every 40 steps from the hand's observed state (each replan
# warm-started with the rest of the plan it replaces, 300 node expansions) -- so that an arm's open-loop and
# replanning rollouts follow the very same first plan, and the arms are paired by seed within each mode. The
# particle planner (100 particles through the model's dropout, the authors' 0.94 / 0.45 thresholds) plans with
# the path-length cost and runs open loop.
name: feedback_horseshoe
description: Open loop against replanning every 40 steps on the Fig. 4 horseshoe (STANDARD, H-CRITIC, CRITIC), against open loop searching as long, and the particle planner.
kind: planning
extends: horseshoe.yaml
planning:
  variants:
    - STANDARD
    - H-CRITIC
    - CRITIC
    - {name: STANDARD-R40, cost: {name: path_length}, execution: {name: replan, k: 40, iterations: 300}}
    - {name: H-CRITIC-R40, cost: {name: moving_average}, critic: H-CRITIC,
       execution: {name: replan, k: 40, iterations: 300}}
    - {name: CRITIC-R40, cost: {name: moving_average}, critic: CRITIC,
       execution: {name: replan, k: 40, iterations: 300}}
    - {name: PARTICLE, cost: {name: path_length}, planner: {particles: {count: 100}}}
    # Feedback against searching longer: open loop with the iterations a replanning execution spends in all (its
    # first plan's 4,000 and its replans', 1,326 for STANDARD-R40 in the 20-seed run), so that both modes plan
    # equally long per execution; paired by seed with the 4,000-iteration arms.
    - {name: STANDARD-EQ40, cost: {name: path_length}, planner: {iterations: 5300}}
  # Fifty plan seeds (the pairs the study asks for): ~16,500 worker-seconds, 2.3 h on 2 cores (a replanning cell
  # costs ~3x an open-loop one). The committed run grew with `run --reuse-cells` (docs/guide.md, "Growing a
  # study"): from a 20-seed run of the first seven arms to 50 seeds, then from that run with the longer search.
  seeds: 50
  rollouts: 10
profiles:
  quick:
    planning:
      variants:
        - STANDARD
        - H-CRITIC
        - {name: STANDARD-R40, cost: {name: path_length}, execution: {name: replan, k: 40, iterations: 200}}
        - {name: H-CRITIC-R40, cost: {name: moving_average}, critic: H-CRITIC,
           execution: {name: replan, k: 40, iterations: 200}}
        - {name: PARTICLE, cost: {name: path_length}, planner: {particles: {count: 30}}}
      seeds: 2
      rollouts: 3
