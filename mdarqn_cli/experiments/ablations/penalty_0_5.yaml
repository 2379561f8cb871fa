# Fig. 5: failure penalty 0.5.
base: ../paper.yaml
reward:
  failure_penalty: 0.5
