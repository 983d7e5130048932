# DGMRL and EPRL under the gate recipe (dgmrl_gate, eprl_gate: the gate over a prior of each method's
# encoder, docs/training.md) on every scenario, three seeds: 24 runs of 50,000 simulation steps. Beside
# another run on a 2-core CPU an eprl_gate run takes 0.3-0.5 h and a dgmrl_gate run 1.2-1.7 h, and
# each method's prior is fitted once per scenario first (8-45 min): about 16-20 h in all with
# PARALLEL=2 (resumable).
# prior_gate (the gate over the shared prior) is left out: `make train ALGO=prior_gate`. Every run is
# evaluated on the 200 held-out test episodes of its best.pt, which was chosen on validation traffic.
#   make campaign CAMPAIGN=gate PARALLEL=2     (or: python -m dgmrl_sumo campaign run gate --parallel 2)
# Keys as in paper.yaml.
description: dgmrl_gate and eprl_gate, 3 seeds on every scenario (50k steps)
storage: runs/campaigns/gate
committed: checkpoints
steps: 50000
eval_episodes: 200
device: cpu                     # the gate's networks are small; its time is SUMO's
resources:
  cpus: 1
  gpus: 0
  memory_gb: 2
retries: 3
set: {}
overrides: {}
grid:
  - methods: [dgmrl_gate, eprl_gate]
    scenarios: [left_turn, roundabout_easy, roundabout_medium, roundabout_hard]
    seeds: [0, 1, 2]
