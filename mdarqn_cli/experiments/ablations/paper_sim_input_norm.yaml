# Issue 11's learner ablation, "input scaling" (README "Does the agent learn?"): paper-sim (penalty 1, Adam) with
# each stream's input standardised by fixed per-modality constants (agent.input_norm, a named deviation;
# networks.INPUT_STATS: grey 0.41 +- 0.14, depth 0.36 +- 0.39, against the paper's [0, 1]).
base: ../paper-sim.yaml
agent:
  input_norm: true
