# EPRL under the cautious gate recipe with its acting rule chosen per scenario on validation traffic:
# eprl_cautious_gate with `gate.follow_action: auto`, as dgmrl_auto_gate is to dgmrl_cautious_gate.
extends: eprl_cautious_gate
gate:
  follow_action: auto
