# DGMRL and EPRL under the cautious gate with the acting rule chosen per scenario on validation
# (`dgmrl_auto_gate`, `eprl_auto_gate`; round 24 of docs/notebook/2026-12-18-recipe-screening.md),
# three seeds on each roundabout, 50k steps, over the committed priors of dgmrl_gate and eprl_gate
# (found by their key, nothing is fitted). left_turn is not in the grid: there the choice is the
# slowest member for both priors (validation 0.85 against 0.80, 0.91 against 0.75), so its runs
# are cautious_gate.yaml's. A run takes 35-60 min beside another on a 2-core CPU.
#   make campaign CAMPAIGN=auto_gate PARALLEL=2
# Exports go to results/auto_gate/ as records (config, training log, validation history, the
# acting rule's choice, test episodes); git ignores their weights (*.pt), for the size budget.
# Keys as in paper.yaml.
description: DGMRL and EPRL under the cautious gate, acting rule chosen on validation, 3 seeds on each roundabout (50k steps)
storage: runs/campaigns/auto_gate
committed: results/auto_gate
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
  - methods: [dgmrl_auto_gate, eprl_auto_gate]
    scenarios: [roundabout_hard, roundabout_medium, roundabout_easy]
    seeds: [0, 1, 2]
