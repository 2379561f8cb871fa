# ablations/paper_sim_still_head_shuffled_n_step_4 acting with averaged weights (a named deviation, issue 11;
# README "Acting with averaged weights"): the robot collects and is evaluated with an average of the online
# weights over the updates (alpha_k = max(1/H, 1/k); Polyak & Juditsky 1992, for DQN Nikishin et al. 2018), while
# learning and the target network stay the paper's. Forked at day 7, 80 more updates on the same memory moved the
# shuffled-turns network from never waiting to waiting at 310 of 560 test steps: the day's greedy gestures are a
# near-tie that the last updates break, noise an average removes. H = 800, one day's updates: on a validation walk
# (a test set of seed 3, not the campaigns' test set) averaging the shuffled-turns seed-0 campaign's day-end
# networks over the last three days (mean age one day, as H = 800) scored 0.633 over the 14 days against 0.573 for
# each day's own network, the best of the windows of 1, 2, 3, 5 and 14 days and of day-wise averages of decay 0.5
# and 0.75.
base: paper_sim_still_head_shuffled_n_step_4.yaml
agent:
  weight_average: 800
