# ablations/paper_sim_still_head_n_step_4 with its 4-step returns cut at exploration (a named deviation, issue 11;
# README "n-step returns cut at exploration"): m also stops before the first later step whose logged action was
# exploratory (Watkins's Q(lambda), Sutton and Barto 12.10), so a return holds the greedy policy's rewards, not the
# exploring one's. Exploring in turn, an exploratory wave is followed by a handshake whenever the next step explores
# too, and the in-turn run's day 14 waved at 53 of the 77 test steps where a hand is held out. Measured first on the perfect-perception learner
# (`mdarqn env reward-probe -c THIS --seed 3 -w 1`, the validation walk): its preference for the handshake where a
# hand is held out on the last day 0.635 against 0.247 without the cut; mean accuracy over the days 0.746 against
# 0.722, the last day 0.813 either way.
# The network (seed 0, days 1-7) learns as at n = 1 (mean 0.441 against 0.461; uncut 0.556): epsilon stays above
# 0.55 over the campaign, so the cut leaves the memory's returns 1.03-1.31 steps long on average. Not adopted.
base: paper_sim_still_head_n_step_4.yaml
learn:
  n_step_cut: exploratory
