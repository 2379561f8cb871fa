# A reduced-scale Table I (issue 11): MDARQN with augmentation, MDARQN without it, and MDQN, 2 seeds each, on a
# 3-day version of learncheck (the paper-sim agent: penalty 1, Adam, a gesture cost; see paper-sim.yaml): 400 steps and 400
# updates per stream a day (mini-buffer 1,000, 10 passes of 25), a 300-step test set, 100 live steps.
# About 70-90 minutes on 2 cores with the local backend (one member at a time):
#   mdarqn sweep run table1-quick --workers 1 && mdarqn report runs/table1-quick
# The report's Table I section states the ordering found beside the paper's, whatever it is.
name: table1-quick
base: ../learncheck.yaml
set:
  collect.steps_per_day: [400]
  learn.mini_buffer: 1000
members:
  - {name: mdarqn-aug, model: mdarqn, augment: true}
  - {name: mdarqn, model: mdarqn, augment: false}
  - {name: mdqn, model: mdqn, augment: false}
grid:
  seed: [0, 1]
retries: 1
resources: {cpus: 2}
