# Issue 11's learner ablation, "the fusion" (README "A blind stream's veto"): paper-sim (penalty 1, Adam, a gesture cost, the whole memory) with each
# stream weighted in the fusion by max(0, 2 AUC - 1), the AUC of its Q(s, handshake) over the replay memory's
# taken against refused handshakes at the end of each learn day (agent.fusion_weights, a named deviation;
# agent/reliability.py), against the paper's 1/2 each. A stream blind to the handshake cue then has no say.
base: ../paper-sim.yaml
agent:
  fusion_weights: handshake_auc
