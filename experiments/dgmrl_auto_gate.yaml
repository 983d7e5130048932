# DGMRL under the cautious gate recipe with its acting rule chosen per scenario on validation traffic
# (docs/training.md, "The cautious gate"; docs/notebook/2026-12-18-recipe-screening.md, round 24):
# dgmrl_cautious_gate, but `follow` drives by the slowest member or by the members' mean, whichever
# the prior alone drives better on the validation episodes at the start of the run (the choice is
# the run's follow_action.json). On left_turn that is the slowest member, on roundabout_hard the mean.
extends: dgmrl_cautious_gate
gate:
  follow_action: auto
