# Table I row MDQN: the authors' baseline network.
base: ../paper.yaml
agent:
  model: mdqn
augment:
  enabled: false
