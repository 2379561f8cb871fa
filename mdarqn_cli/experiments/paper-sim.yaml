# The paper's protocol with the two deviations the simulated world needs before it learns in 800 updates a day
# (issue 11; README "Does the agent learn?", which holds the ablation that measured them):
# - reward.failure_penalty 1, as in the authors' MDARQN learning code. At the paper's -0.1 a handshake pays on
#   average above a 9 % success rate, so a network that only partly tells states apart offers its hand
#   everywhere (measured: always handshake after 800 updates).
# - learn.optimizer adam. The authors' centred RMSProp with eps 0.01 inside the root moves the trunk by
#   lr * g / 0.1 with trunk gradients of 1e-6..5e-4: the network stays input-blind (measured: the held-out AUC
#   of its handshake values 0.6-0.7 after 300 updates, against 0.8-0.87 with Adam).
# - agent.loss_steps last: the Huber loss on step 8, the step the action is chosen from (the paper's text);
#   the authors' code used all 8.
# Everything else is paper.yaml: both streams, attention, augmentation, 800 updates a stream a day.
base: paper.yaml
agent:
  loss_steps: last
learn:
  optimizer: adam
reward:
  failure_penalty: 1
