# EPRL under the cautious gate recipe: eprl_gate's prior (EPRL's CNN) and settings, with the
# changes of dgmrl_cautious_gate (follow drives the slowest member's speed; options follow, stop, go).
extends: eprl_gate
gate:
  follow_action: slowest_member
  options: [follow, stop, go]
