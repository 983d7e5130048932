# Ablation (Table III): DGMRL with concatenation instead of cross-attention fusion.
family: sac_kl
encoder:
  fusion: concat
