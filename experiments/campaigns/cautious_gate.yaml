# DGMRL and EPRL under the cautious gate recipe (round 22b of docs/notebook/2026-12-18-recipe-screening.md):
# each method's gate recipe with `follow` driving its prior's slowest member and a go option. Three
# seeds on every scenario, 50k steps; each method's prior is the committed one of its gate recipe
# (checkpoints/<scenario>/<method>_gate/... is found by its key, nothing is fitted). A run takes
# 35-60 min beside another on a 2-core CPU.
#   make campaign CAMPAIGN=cautious_gate PARALLEL=2
# Exports go to results/cautious_gate/, where git keeps each run's record (config, training log,
# validation history, test episodes) and ignores its weights (*.pt: the gate, about 5 MB, and a copy
# of its prior), for the repository's size budget; `make bench` lists the runs from their records.
# Keys as in paper.yaml.
description: DGMRL and EPRL under the cautious gate recipe, 3 seeds on every scenario (50k steps)
storage: runs/campaigns/cautious_gate
committed: results/cautious_gate
steps: 50000
eval_episodes: 200
device: cpu
resources:
  cpus: 1
  gpus: 0
  memory_gb: 2
retries: 3
set: {}
overrides: {}
grid:
  - methods: [dgmrl_cautious_gate, eprl_cautious_gate]
    scenarios: [left_turn, roundabout_easy, roundabout_medium, roundabout_hard]
    seeds: [0, 1, 2]
