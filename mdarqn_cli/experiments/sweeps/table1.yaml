# Table I (Qureshi et al., ICRA 2017, section VI): MDARQN with augmentation, MDARQN without it, and the
# MDQN baseline, each over 3 seeds, on the paper's 14-day protocol: 9 campaigns, in runs/table1/.
name: table1
base: ../paper.yaml
members:
  - {name: mdarqn-aug, model: mdarqn, augment: true}
  - {name: mdarqn, model: mdarqn, augment: false}
  - {name: mdqn, model: mdqn, augment: false}
grid:
  seed: [0, 1, 2]
retries: 2
resources: {cpus: 2}
