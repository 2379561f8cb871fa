# paper-sim with the crop pooled 3x3 (ablations/paper_sim_downsample_3), exploring in turn and with a head that
# never turns (named deviations, issue 11; README "Exploring in turn, with a still head"): the authors' released
# histories explore wait, look, wave, handshake in turn on days 1-3 (`policy.exploration: cyclic`); on paper-sim's
# day 1 the paper's steering left a hand in view at 199 of 2,009 steps, a head that never turns at 306, the share
# of the unrendered world, and 67 hands were taken against 55.
base: paper_sim_downsample_3.yaml
policy:
  exploration: cyclic
steering:
  attention: false
  stimulus: false
