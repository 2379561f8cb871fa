# Issue 11's day-1 ablation (README): Adam and failure penalty 1.
base: ../paper.yaml
learn:
  optimizer: adam
reward:
  failure_penalty: 1
