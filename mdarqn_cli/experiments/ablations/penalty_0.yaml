# Fig. 5: failure penalty 0.
base: ../paper.yaml
reward:
  failure_penalty: 0
