# paper-sim with the crop mean-pooled 3x3 before a trunk sized for the same 7x7 grid (`agent.downsample`, a named
# deviation; README "A smaller image"): a seventh of the trunk's multiply-adds, an MDARQN learner update in about
# 0.3 of the paper's time on these CPUs.
base: ../paper-sim.yaml
agent:
  downsample: 3
