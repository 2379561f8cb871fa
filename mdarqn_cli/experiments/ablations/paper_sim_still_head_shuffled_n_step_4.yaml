# ablations/paper_sim_still_head_n_step_4 exploring in shuffled turns (a named deviation, issue 11; README
# "Exploring in shuffled turns"): every turn of four steps still explores wait, look, wave and handshake once
# each, but in an order drawn afresh per turn. In turn, an exploratory wave is followed by a handshake whenever the
# next step explores too, so a wave's 4-step return holds that handshake's reward and, where a hand is held out, the
# wave earns nearly the handshake's target: the three networks in turn waved or looked at most held-out hands on day
# 14 (TPR 0.29-0.36), and the learner that sees perfectly preferred the handshake there at only 0.247 of its
# choices. Measured before adoption with `mdarqn env reward-probe` on the validation walk (--seed 3), never the test
# walk.
base: paper_sim_still_head_n_step_4.yaml
policy:
  exploration: shuffled
