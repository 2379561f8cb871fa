# All 14 days of the protocol, scaled down so that `make demo` ends in a few minutes on 2 cores:
# 30 steps a day, 4 updates a day per stream on minibatches of 8, a 200-step test set (48 until 2026-12-20: too few
# steps for its baselines to mean anything; always-look scored 0.854 there against 0.5575 over calibrate's 2,000).
base: paper.yaml
precision: auto          # bf16 where the processor has it (frozen at `campaign new`)
learn:
  replay_capacity: 420
  mini_buffer: 32
  passes: 1
  minibatch: 8
  checkpoint_every: 2
policy:
  anneal_steps: 840      # the paper anneals over about twice its 13,931 steps: the same shape here
collect:
  steps_per_day: [30]
  episode_steps: 15
  workers: 1   # the days are short: worker start-up would cost more than it saves
evaluate:
  test_steps: 200
  live_steps: 15
  overlays: 4
