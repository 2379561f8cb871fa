# ablations/paper_sim_still_head_shuffled_n_step_4 with the learning rate annealed over each day (a named deviation,
# issue 11; README "The day's last updates pick its gestures"): update k of a day's K runs at
# lr * (1 + cos(pi k / K)) / 2, restarting at lr each day. The diagnosis: the shuffled-turns campaign (seed 0)
# forked at day 7 with 880 updates instead of 800 repeated the first 800 bit for bit, and its greedy policy went from
# never waiting (0 of 560 test steps) to waiting at 310: where the last updates at the full rate leave the network,
# not the day's memory, picks the gestures. That read the test set's greedy actions; the schedule has no parameter
# chosen from them (half a cosine to 0, the textbook form).
base: paper_sim_still_head_shuffled_n_step_4.yaml
learn:
  lr_schedule: cosine
