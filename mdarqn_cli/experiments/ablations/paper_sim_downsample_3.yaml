# paper-sim with the crop mean-pooled 3x3 before a trunk sized for the same 7x7 grid (`agent.downsample`, a named
# deviation; README "A smaller image"): an MDARQN update costs about a seventh of the paper's on these CPUs, so a
# stream trained supervised in the probe's time sees four times the worlds for four times the updates.
base: ../paper-sim.yaml
agent:
  downsample: 3
