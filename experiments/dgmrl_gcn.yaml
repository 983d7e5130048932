# Ablation (Table II): DGMRL with a plain GCN instead of STC-DGNN.
family: sac_kl
encoder:
  graph_encoder: gcn
