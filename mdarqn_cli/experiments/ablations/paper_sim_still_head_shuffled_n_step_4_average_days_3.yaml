# ablations/paper_sim_still_head_shuffled_n_step_4 acting with the mean of the last three day-end online networks
# (a named deviation, issue 11; README "Acting with averaged weights"; SWA's average of cycle ends, Izmailov et al.
# 2018): the robot collects and is evaluated with it, while learning and the target network stay the paper's.
# Chosen on a validation walk (a test set of seed 3, not the campaigns' test set): averaging the day-end networks of
# the last three days scored 0.633 over the shuffled-turns seed-0 campaign's 14 days against 0.573 for each day's
# own, the best of the windows of 1, 2, 3, 5 and 14 days; 0.556 against 0.545 on the weight_average campaign's
# online networks and 0.575 against 0.548 on the dueling run's 12 days. The average over every update
# (weight_average 800) did not carry over: it waved at most test steps (mean 0.511 against 0.590).
base: paper_sim_still_head_shuffled_n_step_4.yaml
agent:
  average_days: 3
