# Fig. 5: failure penalty 0.1.
base: ../paper.yaml
reward:
  failure_penalty: 0.1
