# Two tiny members on the smoke config (MDARQN with augmentation, and the MDQN baseline), one day each:
# for tests and a quick look at a sweep (`mdarqn sweep experiments/sweeps/smoke.yaml`).
name: smoke
base: ../smoke.yaml
set:
  days: 1
  collect.steps_per_day: [6]
  collect.episode_steps: 3
  learn.mini_buffer: 4
  learn.passes: 1
  learn.minibatch: 2
  evaluate.test_steps: 4
  evaluate.live_steps: 2
  evaluate.overlays: 2
  evaluate.batch: 2
members:
  - {name: mdarqn-aug, model: mdarqn, augment: true}
  - {name: mdqn, model: mdqn, augment: false}
retries: 1
