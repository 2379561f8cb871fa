# paper-sim with every augmentation crop box within 10 pixels of the centre crop's (augment.max_shift, a named
# deviation). The paper's boxes lie anywhere in the 320x240 frame, up to 61 pixels off: one augmented experience
# in ten then shows another label than the centre crop the agent acted on (README, "Crops far from the centre").
base: ../paper-sim.yaml
augment:
  max_shift: 10
