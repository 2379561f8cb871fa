# All 14 days of the protocol, scaled down so that `make demo` ends in a few minutes on 2 cores.
base: paper.yaml
precision: fp32
learn:
  replay_capacity: 600
  mini_buffer: 64
  passes: 1
  minibatch: 16
  checkpoint_every: 2
policy:
  anneal_steps: 560      # the same shape of schedule over the scaled-down campaign
collect:
  steps_per_day: [40]
  episode_steps: 20
evaluate:
  test_steps: 80
  live_steps: 20
  overlays: 4
