# Ablation (Table II) under the gate recipe: dgmrl_gate with a prior whose graph encoder is a GCN
# followed by a GRU over the node embeddings. The gate reads the prior's features, so the encoder
# that is ablated is the prior's (fitted for this method, cached apart from the others). The GCN row
# of this table under the recipe is prior_gate (the shared prior's encoder is the static GCN).
extends: dgmrl_gate
prior:
  encoder:
    graph_encoder: gcn_gru
