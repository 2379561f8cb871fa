# Issue 11's learner ablation (README "Does the agent learn?"): paper-sim (penalty 1, Adam, a gesture cost, the whole memory) with each trunk
# feature vector a_l layer-normalised before attention and the LSTM (agent.feature_norm, a named deviation).
base: ../paper-sim.yaml
agent:
  feature_norm: true
