# The simulated compliant hand shared by every scenario (values: bench_critic/hand/config.py and
# params.py document why each default is what it is). Override fields in a scenario as needed.
hand:
  variation:
    enabled: true
    action_noise: 0.2
  grasp:
    grasp_load_n: 6.0
execution:
  executor: local
  workers: 2
