# The paper's protocol with the deviations measured to help the simulated world's learner
# (issue 11; README "Does the agent learn?" has the table and the command that made it):
# - reward.failure_penalty 1, as in the authors' MDARQN learning code. At the paper's -0.1 a handshake pays on
#   average above a 9 % success rate, so the greedy policy offers its hand everywhere (always handshake after
#   300 day-1 updates, and after 800 in an earlier run); at -1 the held-out handshake AUC after 300 updates is
#   0.801 against the paper's 0.686 (`mdarqn env dqn-probe`, depth stream, 1,500 day-1 steps).
# - learn.optimizer adam. The authors' centred RMSProp with eps 0.01 inside the root moves trunk weights by
#   about lr * g / 0.1 with trunk gradients of 1e-6..5e-4. Adam reaches the same AUC sooner: 0.820 after 100
#   updates against 0.744 (both at penalty 1; one seed, so a small effect).
# - learn.gesture_cost 0.02 with learn.replay_capacity 14000 (every experience of the 14 days; the paper keeps the
#   3,750 most recent). Where nobody is to be engaged the paper's reward ties waiting with a look or a wave, and
#   the other rules' leads for their labels are a few hundredths, under two standard errors of a day's targets
#   in a memory of 3,750, so the day's sample picks the gestures. The whole memory halves those errors and a cost of
#   0.02 per look or wave breaks the tie toward waiting. Measured with `mdarqn env reward-probe` (a learner that
#   sees exactly what the oracle reads) on two validation walks (--seed 3 and 4), 6 runs each: mean accuracy over
#   days 8-14 0.742 -> 0.899, day 14 0.857 -> 0.901; the cost alone 0.809-0.829, the memory alone 0.746
#   (README, "A gesture is not free").
# Everything else is paper.yaml: both streams, attention, augmentation, the loss at all 8 steps, 800 updates
# per stream a day. Its greedy policy offers its first correct hands at about 750 day-1 updates and reaches TPR
# 0.596 at FPR 0.053 by 1,500 (`env dqn-probe -c paper-sim --updates 1500`).
base: paper.yaml
learn:
  optimizer: adam
  gesture_cost: 0.02
  replay_capacity: 14000
reward:
  failure_penalty: 1
