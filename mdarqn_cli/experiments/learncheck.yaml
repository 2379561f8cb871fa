# A learning check (issue 11): the paper-sim agent (both streams, attention, augmentation) on a short campaign:
# 3 days of 600 steps, 600 updates per stream a day (10 passes of 1,500 / 25). Targets on day 3: accuracy >= 0.85,
# TPR >= 0.8, FPR <= 0.1, live handshake ratio >= 0.6 (not met yet; README "Does the agent learn?").
base: paper-sim.yaml
days: 3
learn:
  mini_buffer: 1500
collect:
  steps_per_day: [600]
evaluate:
  test_steps: 300
  live_steps: 100
  overlays: 4
