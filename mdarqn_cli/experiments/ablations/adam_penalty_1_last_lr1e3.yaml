# Issue 11's day-1 ablation (README): adam_penalty_1_last at lr 1e-3.
base: adam_penalty_1_last.yaml
learn:
  lr: 0.001
