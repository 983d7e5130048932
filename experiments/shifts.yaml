# Distribution shifts for `bench --shift NAME` / `make bench-shift` (docs/generalisation.md).
# Evaluation only: no policy is trained or chosen on them; every cell drives the held-out test seeds.
# Paths are relative to the project root (or absolute).
#
#   methods      the rows of the table: reference drivers (expert, constant_speed), prior (each
#                scenario's committed checkpoints/<scenario>/prior.pt driving alone) and methods of
#                experiments/ (every committed seed of checkpoints/<scenario>/<method>/)
#   shifts       name -> {description, scenarios}; scenarios maps each scenario the shift applies
#                to (the others show "n/a") to what changes there, one or more of:
#     density      another traffic density of the scenario's catalogue entry (low / medium / high)
#     routes       another background route file (.rou.xml); not with density
#     net          another network (.net.xml), e.g. a variant built by `make nets` from networks/
#     depart_lane  the ego's departure lane (on a network with more lanes, the one that still turns)
#
# "One density step" follows the catalogue's ladder low < medium < high; past its ends (up from
# roundabout_hard's high, down from roundabout_easy's low) it is a route file scaled by the step
# ratio beside it (experiments/scripts/shift_routes.py, which also writes the aggressive variants).
methods: [expert, constant_speed, prior, dgmrl, eprl, ppo]
shifts:
  denser:
    description: "background traffic one density step up"
    scenarios:
      left_turn: {density: high}
      roundabout_easy: {density: medium}
      roundabout_medium: {density: high}
      roundabout_hard: {routes: routes/roundabout_very_high.rou.xml}
  sparser:
    description: "background traffic one density step down"
    scenarios:
      left_turn: {density: low}
      roundabout_easy: {routes: routes/roundabout_very_low.rou.xml}
      roundabout_medium: {density: low}
      roundabout_hard: {density: medium}
  aggressive:
    description: "the same traffic, driven aggressively: smaller gaps (minGap x 0.5, tau x 0.7), more impatience (+0.4) and imperfection (sigma +0.2)"
    scenarios:
      left_turn: {routes: routes/left_turn_medium_aggressive.rou.xml}
      roundabout_easy: {routes: routes/roundabout_low_aggressive.rou.xml}
      roundabout_medium: {routes: routes/roundabout_medium_aggressive.rou.xml}
      roundabout_hard: {routes: routes/roundabout_high_aggressive.rou.xml}
  more_lanes:
    description: "an edited road: the left turn's main road with three lanes each way (the ego in the left one, which turns), the roundabout with two circulating lanes"
    scenarios:
      left_turn: {net: networks/left_turn_3lane.net.xml, depart_lane: 2}
      roundabout_easy: {net: networks/roundabout_2lane.net.xml}
      roundabout_medium: {net: networks/roundabout_2lane.net.xml}
      roundabout_hard: {net: networks/roundabout_2lane.net.xml}
