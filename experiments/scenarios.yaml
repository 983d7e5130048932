# Scenario catalogue. Paths are relative to the project root (or absolute).
# Adding a scenario = a network + route files + an entry here; no code change.
#
#   net            the SUMO network (.net.xml)
#   traffic        background route files per density (low / medium / high)
#   density        the default density (an env keyword overrides it)
#   ego.route      the ego's edges, in order
#   ego.depart_lane / depart_pos / depart_speed   where and how the ego enters (pos in m on the first edge)
#   ego.warmup_s   [min, max]: seconds of background traffic before the ego enters, drawn per episode
#   goal           the ego succeeds when it is on goal.edge at lane position >= goal.pos (m)
#   max_steps      step cap (0.1 s steps); the episode is truncated there
#   seeds          SUMO traffic seeds [lo, hi) (hi excluded): training draws from train at random;
#                  test episode i (reset seed i) uses test seed lo + i mod (hi - lo), so 200 test
#                  episodes see 200 distinct held-out traffic seeds; val (optional) is drawn the same way
#                  and chooses checkpoints (select.rule validation); no two ranges may overlap
scenarios:
  left_turn:
    description: "Unsignalised T-intersection: turn left from the main road across oncoming traffic"
    net: networks/left_turn.net.xml
    traffic:
      low: routes/left_turn_low.rou.xml
      medium: routes/left_turn_medium.rou.xml
      high: routes/left_turn_high.rou.xml
    density: medium
    ego:
      route: [west_in, north_out]
      depart_lane: 1
      depart_pos: 110.0
      depart_speed: 8.0
      warmup_s: [20.0, 40.0]
    goal: {edge: north_out, pos: 30.0}
    max_steps: 400
    seeds: {train: [0, 1000], val: [2000, 2200], test: [1000, 1200]}
  roundabout_easy:
    description: "Roundabout, enter from the south and take the first exit (east), low traffic"
    net: networks/roundabout.net.xml
    traffic:
      low: routes/roundabout_low.rou.xml
      medium: routes/roundabout_medium.rou.xml
      high: routes/roundabout_high.rou.xml
    density: low
    ego:
      route: [south_in, ring_se, east_out]
      depart_lane: 0
      depart_pos: 60.0
      depart_speed: 8.0
      warmup_s: [30.0, 60.0]
    goal: {edge: east_out, pos: 30.0}
    max_steps: 600
    seeds: {train: [0, 1000], val: [2000, 2200], test: [1000, 1200]}
  roundabout_medium:
    description: "Roundabout, enter from the south and take the second exit (north), medium traffic"
    net: networks/roundabout.net.xml
    traffic:
      low: routes/roundabout_low.rou.xml
      medium: routes/roundabout_medium.rou.xml
      high: routes/roundabout_high.rou.xml
    density: medium
    ego:
      route: [south_in, ring_se, ring_en, north_out]
      depart_lane: 0
      depart_pos: 60.0
      depart_speed: 8.0
      warmup_s: [30.0, 60.0]
    goal: {edge: north_out, pos: 30.0}
    max_steps: 600
    seeds: {train: [0, 1000], val: [2000, 2200], test: [1000, 1200]}
  roundabout_hard:
    description: "Roundabout, enter from the south and take the third exit (west), high traffic"
    net: networks/roundabout.net.xml
    traffic:
      low: routes/roundabout_low.rou.xml
      medium: routes/roundabout_medium.rou.xml
      high: routes/roundabout_high.rou.xml
    density: high
    ego:
      route: [south_in, ring_se, ring_en, ring_nw, west_out]
      depart_lane: 0
      depart_pos: 60.0
      depart_speed: 8.0
      warmup_s: [30.0, 60.0]
    goal: {edge: west_out, pos: 30.0}
    max_steps: 600
    seeds: {train: [0, 1000], val: [2000, 2200], test: [1000, 1200]}
