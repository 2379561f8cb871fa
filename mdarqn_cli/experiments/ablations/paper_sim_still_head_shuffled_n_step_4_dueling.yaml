# ablations/paper_sim_still_head_shuffled_n_step_4 with a dueling Q head (a named deviation, issue 11; README "A
# shared value level"): Q = V + A - mean(A). Exploring in shuffled turns with 4-step returns, the fused policy and
# each stream swung between always-wait and never-wait from one day to the next (day 5's depth stream waited at 493
# of 560 test steps, day 7's never), while the value level fell from -0.2 on day 1 to -1.8 on day 14 (mean max-Q,
# the grey stream): the uncorrected 4-step returns hold the exploratory handshakes' penalties, and each daily
# target copy lowers every action's target alike. The paper's head learns that shared level once per action, each
# from its own samples, so the four outputs follow it apart by more than the gaps between the gestures (0.02-0.1);
# the dueling head learns it once, in V, from every sample. Chosen from the training campaign's learn-stage metrics,
# not from any test step.
base: paper_sim_still_head_shuffled_n_step_4.yaml
agent:
  dueling: true
