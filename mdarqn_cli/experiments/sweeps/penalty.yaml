# Fig. 5 (Qureshi et al., ICRA 2017): accuracy against the failure penalty of an unsuccessful handshake
# (reward -penalty, section V-C), MDARQN with augmentation on the paper's protocol: 5 campaigns, in
# runs/penalty/ (add `seed: [0, 1, 2]` to the grid for a spread).
name: penalty
base: ../paper.yaml
grid:
  penalty: [0, 0.1, 0.2, 0.5, 1]
retries: 2
resources: {cpus: 2}
