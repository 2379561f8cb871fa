# Issue 11's day-1 ablation (README): Adam instead of the paper's centred RMSProp.
base: ../paper.yaml
learn:
  optimizer: adam
