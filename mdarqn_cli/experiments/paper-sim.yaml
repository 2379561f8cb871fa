# The paper's protocol with the two deviations measured to help the simulated world's learner on day 1
# (issue 11; README "Does the agent learn?" has the table and the command that made it):
# - reward.failure_penalty 1, as in the authors' MDARQN learning code. At the paper's -0.1 a handshake pays on
#   average above a 9 % success rate, so the greedy policy offers its hand everywhere (always handshake after
#   300 day-1 updates, and after 800 in an earlier run); at -1 the held-out handshake AUC after 300 updates is
#   0.801 against the paper's 0.686 (`mdarqn env dqn-probe`, depth stream, 1,500 day-1 steps).
# - learn.optimizer adam. The authors' centred RMSProp with eps 0.01 inside the root moves trunk weights by
#   about lr * g / 0.1 with trunk gradients of 1e-6..5e-4. Adam reaches the same AUC sooner: 0.820 after 100
#   updates against 0.744 (both at penalty 1; one seed, so a small effect).
# Everything else is paper.yaml: both streams, attention, augmentation, the loss at all 8 steps, 800 updates
# per stream a day. Its greedy policy offers its first correct hands at about 750 day-1 updates and reaches TPR
# 0.596 at FPR 0.053 by 1,500 (`env dqn-probe -c paper-sim --updates 1500`).
base: paper.yaml
learn:
  optimizer: adam
reward:
  failure_penalty: 1
