# Attention ablated: beta fixed to uniform 1/49, same trunk and LSTM.
base: ../paper.yaml
agent:
  attention: false
