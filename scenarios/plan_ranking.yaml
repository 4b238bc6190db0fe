# Issue #11's ranking study: can a critic tell good plans from bad ones before they run? Many STANDARD plans
# on the horseshoe problem (the file below: same hand, data, goal, obstacles and planner), each rolled out
# 10 times on the hand and scored along its segments by every critic. The report gives each critic's ROC AUC
# against rollout failure and its rank correlation with the plans' success rates, beside what path length
# alone achieves. It separates "can the critic rank plans" from "does a search with it find good ones".
extends: horseshoe.yaml
name: plan_ranking
description: STANDARD plans scored by every critic, then rolled out (issue 11's ranking study).
kind: plan_ranking
planning:
  variants: [STANDARD]
  # 60 plans: at the horseshoe's ~73 % STANDARD success about 16 plans fail, enough for an AUC interval
  # of roughly +-0.15.
  seeds: 60
ranking:
  critics: [CRITIC, H-CRITIC, EXACT-GP, ENSEMBLE, MC-DROPOUT, H-CRITIC-R]
profiles:
  quick:
    planning:
      variants: [STANDARD]
      seeds: 6
  paper:
    planning:
      seeds: 200
