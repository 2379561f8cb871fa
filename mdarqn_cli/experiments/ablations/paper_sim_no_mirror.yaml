# paper-sim with both augmentation crops unmirrored (augment.mirror false, a named deviation). A simulated person
# holds out the right hand; its mirror image is a left hand that no test step shows (README, "The simulated world").
base: ../paper-sim.yaml
augment:
  mirror: false
