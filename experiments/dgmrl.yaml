# DGMRL (the paper): STC-DGNN graph encoder + CNN, cross-attention fusion, SAC regularised by
# KL to a behaviour-cloned expert prior. Defaults (lr 5e-5, 200k steps) are in defaults.yaml.
family: sac_kl
encoder:
  modalities: both
  graph_encoder: stc_dgnn
  fusion: attention
