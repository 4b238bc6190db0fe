# The simulated compliant hand shared by every scenario (values: bench_critic/hand/config.py and
# params.py document why each default is what it is). Override fields in a scenario as needed.
hand:
  # The registered hand model (bench_critic/hand/spec.py): padded (the default, smooth) or rigid-palm (the
  # first hand, whose pinch snaps). `--hand NAME` on the command line picks another; a scenario's
  # `hands: {NAME: {...}}` section holds what differs on that hand (its workspace has its own size).
  model: padded
  variation:
    enabled: true
    action_noise: 0.2
  grasp:
    grasp_load_n: 6.0
execution:
  executor: local
  workers: 2
