# Two tiny members on the smoke config (MDARQN with and without augmentation, depth stream only), one
# day of 4 steps each: for tests and a quick look at a sweep (`mdarqn sweep experiments/sweeps/smoke.yaml`).
name: smoke
base: ../smoke.yaml
set:
  days: 1
  streams: [depth]
  collect.steps_per_day: [4]
  collect.episode_steps: 2
  learn.mini_buffer: 2
  learn.passes: 1
  learn.minibatch: 2
  evaluate.test_steps: 4
  evaluate.live_steps: 2
  evaluate.overlays: 2
  evaluate.batch: 2
members:
  - {name: mdarqn-aug, model: mdarqn, augment: true}
  - {name: mdarqn, model: mdarqn, augment: false}
retries: 1
