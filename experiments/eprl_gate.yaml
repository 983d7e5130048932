# EPRL under the gate recipe: prior_gate's settings over a prior of EPRL's encoder, the CNN on the
# bird's-eye view alone, fitted for this method.
extends: prior_gate
prior:
  encoder:
    modalities: image
