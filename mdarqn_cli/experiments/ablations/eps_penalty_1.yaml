# Issue 11's day-1 ablation (README): eps 1e-5 inside the root and failure penalty 1.
base: ../paper.yaml
learn:
  rms_eps: 0.00001
reward:
  failure_penalty: 1
