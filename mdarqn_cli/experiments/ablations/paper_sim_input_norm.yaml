# Issue 11's learner ablation, "input scaling" (README "Does the agent learn?"): paper-sim (penalty 1, Adam, a gesture cost, the whole memory) with
# each grey frame standardised by its own mean and spread (agent.input_norm, a named deviation;
# networks.standardise_frames), against the paper's [0, 1]; depth as in the paper.
base: ../paper-sim.yaml
agent:
  input_norm: true
