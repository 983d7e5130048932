# EPRL (paper ref [16]): the same SAC with the expert prior, image (CNN) encoder alone.
family: sac_kl
encoder:
  modalities: image
