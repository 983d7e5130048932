# Ablation (Table III) under the gate recipe: dgmrl_gate with a prior that fuses the graph and image
# features by concatenation instead of cross-attention. The gate reads the prior's features, so the
# fusion that is ablated is the prior's (fitted for this method, cached apart from the others).
extends: dgmrl_gate
prior:
  encoder:
    fusion: concat
