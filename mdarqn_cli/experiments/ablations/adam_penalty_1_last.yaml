# Issue 11's day-1 ablation (README): Adam, failure penalty 1, the loss on step 8 only.
base: ../paper.yaml
agent:
  loss_steps: last
learn:
  optimizer: adam
reward:
  failure_penalty: 1
