# DGMRL under the gate recipe (docs/training.md, "A gate over the prior"): prior_gate's settings over a
# prior of DGMRL's own encoder, STC-DGNN + CNN with cross-attention fusion, fitted for this method
# (prior.encoder keys the prior, so it is fitted once per scenario and cached apart from the shared one).
extends: prior_gate
prior:
  encoder:
    graph_encoder: stc_dgnn
