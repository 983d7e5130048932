# Tables II and III under the gate recipe, on their two scenarios: dgmrl_gate with a GCN+GRU prior
# (dgmrl_gcn_gru_gate) and with a concatenation prior (dgmrl_concat_gate), seed 0, 50k steps. The
# other rows are runs of other campaigns: STC-DGNN / attention is dgmrl_gate (gate.yaml), GCN is
# prior_gate (the shared prior's encoder). Each method's prior is fitted once per scenario first
# (10-45 min); a run then takes 1.2-1.7 h beside another on a 2-core CPU: about 4-6 h in all with
# PARALLEL=2 (resumable).
#   make campaign CAMPAIGN=ablations_gate PARALLEL=2
# Exports go to results/ablations_gate/, where git keeps each run's record (config, training log,
# validation history, test episodes) and ignores its weights (*.pt: a prior of its own and a gate,
# about 18 MB a run), which the repository's size budget has no room for; `make bench` lists these
# runs from their records where no weights are (the test episodes stored at export), and on a fresh
# clone `campaign status` shows them pending, noting the record and its test success (a record
# without its checkpoint is not a done run).
# Keys as in paper.yaml.
description: Tables II-III under the gate recipe (GCN+GRU and Concat priors), seed 0 (50k steps)
storage: runs/campaigns/ablations_gate
committed: results/ablations_gate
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
  - methods: [dgmrl_gcn_gru_gate, dgmrl_concat_gate]
    scenarios: [left_turn, roundabout_hard]
    seeds: [0]
