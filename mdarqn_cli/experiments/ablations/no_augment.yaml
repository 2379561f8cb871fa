# Table I row MDARQN (no augmentation).
base: ../paper.yaml
augment:
  enabled: false
