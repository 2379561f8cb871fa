# Fig. 5: failure penalty 1.
base: ../paper.yaml
reward:
  failure_penalty: 1
