# ablations/paper_sim_still_head_n_step_4 exploring uniformly, the paper's epsilon-greedy (V-D), instead of in turn
# (named deviations, issue 11; README "n-step returns"). Exploring in turn, the action after an exploratory wave is
# always a handshake, so a wave's 4-step return holds the next step's handshake: on day 14 of the in-turn run the
# network waved at 53 of the 77 test steps where a hand is held out. Chosen on the validation walk of the learner
# that sees perfectly (`mdarqn env reward-probe --seed 3`, penalty 0.5, n = 4): mean accuracy 0.915 exploring
# uniformly (paper-sim at penalty 0.5) against 0.722 for the still-head config in turn. The head stays still (it
# keeps more hands in view).
base: paper_sim_still_head_n_step_4.yaml
policy:
  exploration: uniform
