# Issue 11's day-1 ablation (README): the Huber loss on step 8 only (the authors' code used all 8).
base: ../paper.yaml
agent:
  loss_steps: last
