# ablations/paper_sim_downsample_3_still_head with the penalty at 0.5 and 4-step returns (named deviations, issue
# 11; README "n-step returns"): y = r_i + gamma r'_{i+1} + gamma^2 r'_{i+2} + gamma^3 r'_{i+3} + gamma^4 max Q_target
# (s_{i+4}), stopping where the episode or day ends. With one Bellman backup a day a look's target holds only
# yesterday's value of the next frames, flat while no hand pays; four steps are one turn of the cyclic
# exploration, so every exploratory window holds one handshake. n = 4 was fixed before anything was measured.
base: paper_sim_downsample_3_still_head.yaml
reward:
  failure_penalty: 0.5
learn:
  n_step: 4
