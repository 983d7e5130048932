# Ablation (Table II): DGMRL with a GCN followed by a GRU over the node embeddings.
family: sac_kl
encoder:
  graph_encoder: gcn_gru
