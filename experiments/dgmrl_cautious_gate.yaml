# DGMRL under the cautious gate recipe (docs/training.md, "A gate over the prior"; chosen in
# docs/notebook/2026-12-18-recipe-screening.md, round 22b): dgmrl_gate's prior and settings, with
# `follow` driving the slowest member's speed instead of the members' mean and a third option, go
# (full speed for 0.5 s), that ends the stops the cautious prior does not end itself.
extends: dgmrl_gate
gate:
  follow_action: slowest_member
  options: [follow, stop, go]
