# The paper's Fig. 4 benchmark: the goal hidden inside a horseshoe obstacle, little clearance to enter
# it. Every variant plans from the same grasp with the same model, classifier and seeds; each plan is
# rolled out 10 times on the hand. Values for the first (rigid-palm) hand's smaller workspace are under
# `hands:`.
name: horseshoe
description: Goal region inside a horseshoe obstacle (paper Fig. 4).
kind: planning
extends: parts/hand.yaml
seed: 1
data:
  episodes: 800
  max_steps: 1000
planning:
  # The paper's five variants, two self-uncertainty baselines and the repaired history critic.
  variants: [STANDARD, CRITIC, H-CRITIC, EXACT-GP, ENSEMBLE, MC-DROPOUT, H-CRITIC-R]
  # Twenty plans per variant, from a power estimate: rollouts of one plan are correlated (intra-plan
  # correlation 0.65 at ten plans per variant), so the plans are what the intervals count. At ten plan
  # pairs the paired differences had a spread that needs ~16-18 pairs for 80 % power against CRITIC's and
  # MC-DROPOUT's -37 / -46 points, and 20 pairs give 80 % power against about +/-35 points -- enough for
  # the paper's +43.7 (H-CRITIC - STANDARD), not for the few points the other variants differ by.
  seeds: 20
  rollouts: 10
  # The padded hand's workspace is a ~58 x 44 mm banana (results/collect/padded-default/workspace.png)
  # around the grasp at (0, -98). The goal (planned to 2.75 mm, reached within 4 mm: the authors' 5.5 : 8 mm
  # ratio) sits on the bowl's right flank inside a 2.5 mm thick horseshoe whose 100-degree mouth opens
  # towards the palm: the straight line from the grasp runs into its wall, so the path must rise towards
  # the palm, cross over and come down into the mouth (9 mm wide at its inner edge, 6 mm once the
  # clearance is kept: a rollout that drifts by the model's typical error hits or misses the wall).
  goals:
    - center: [15.0, -92.0]
      radius: 2.75
      success_radius: 4.0
      obstacles:
        - horseshoe: {center: [15.0, -92.0], inner_radius: 6.0, outer_radius: 8.5, opening_deg: 100,
                      direction_deg: 100}
  workspace: {cell_mm: 1.0, min_visits: 20}
  # At least the model's median open-loop error over a plan's length: 1.08 / 1.25 mm after 80 / 120
  # steps on held-out episodes (the default model, measured with bench_critic.models.evaluate).
  clearance_mm: 1.5
  failure_threshold: 0.5
  # At 4,000 iterations STANDARD's and H-CRITIC's best cost falls by under 1 % in the second half of the
  # budget (converged); the other critic costs' still falls by 5-18 % (results/horseshoe/default/report.md,
  # "Convergence"): the moving-average cost keeps rewarding more, shorter edges.
  planner:
    iterations: 4000
hands:
  rigid-palm:
    # The first hand's workspace is about 32 x 18 mm (results/rigid-palm/collect/horseshoe-default): the goal
    # (planned to 2.5 mm, reached within 4 mm) inside a 2 mm thick horseshoe whose 80-degree mouth faces the
    # middle of the workspace.
    planning:
      goals:
        - center: [6.0, -71.0]
          radius: 2.5
          success_radius: 4.0
          obstacles:
            - horseshoe: {center: [6.0, -71.0], inner_radius: 4.0, outer_radius: 6.0, opening_deg: 80,
                          direction_deg: 150}
      clearance_mm: 0.5
profiles:
  quick:
    # The README's main job, sized to work for any root seed (scripts/quick_seeds.py; results/quick-seeds/: over
    # seeds 1-10 every variant solves >= 87 % of its plans and some variant reaches the goal in 9 of the 10). At
    # 64 episodes the 2 mm workspace missed the cells above the horseshoe's mouth for some seeds (8, 1000: the
    # goal cut off from the start, which the run now refuses before planning); 128 connect it for each of them.
    data:
      episodes: 128
      max_steps: 400
    critics:
      samples: 1500
      hyper_subsample: 300
      exact_gp_points: 300
    models:
      ensemble: {members: 3}
      mc_dropout: {passes: 8}
    planning:
      variants: [STANDARD, CRITIC, H-CRITIC]
      # Three plans per variant: with two, some variant reached the goal in 8 of seeds 1-10 (not in 4 and 7), at the
      # criterion's edge; the third plan reaches it in seed 7 too, for a third more planning time.
      seeds: 3
      rollouts: 5
      workspace: {cell_mm: 2.0, min_visits: 3}
      # The failure classifier learns from the ~65-105 failing transitions of these episodes: at 0.5 it refused
      # 12-42 % of the held-out episodes' transitions above the horseshoe (y > -88 mm, none failing), walling off
      # the way over it (seeds 2 and 7 solved nothing); at 0.8 it refuses 0-19 % of them and still flags 42-86 %
      # of the failing transitions (0.5: 76-97 %).
      failure_threshold: 0.8
      # The first solution came after 200-3,900 iterations (seeds 1-10); at 1,500 most plans had none.
      planner:
        iterations: 4000
  paper:
    # The paper's simulated data: 1,631,225 transitions over 719 episodes (2,269 steps each on
    # average). Our hand's random episodes end sooner (~320 steps at the default cap), so this profile
    # matches the transition count instead: ~5,200 episodes. For Ray.
    data:
      episodes: 5200
      max_steps: 4000
    critics:
      samples: 100000
    planning:
      seeds: 20
      planner:
        iterations: 20000
