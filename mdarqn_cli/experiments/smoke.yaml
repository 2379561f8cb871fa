# Tiny, for tests: 3 days, a few steps, a couple of updates.
base: paper.yaml
days: 3
precision: fp32
learn:
  replay_capacity: 100
  mini_buffer: 8
  passes: 2
  minibatch: 4
  checkpoint_every: 1
policy:
  anneal_steps: 60
collect:
  steps_per_day: [12]
  episode_steps: 4
  workers: 1
evaluate:
  test_steps: 8
  live_steps: 4
  overlays: 2
  batch: 4
