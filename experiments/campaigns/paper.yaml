# The paper's protocol: Table I (5 methods x 4 scenarios) and the Table II / III ablations, 5 seeds,
# 200k env steps each, every run evaluated on 200 held-out test episodes. 130 runs: GPU machines or
# a Ray cluster (`python -m dgmrl_sumo campaign run paper --backend ray --address auto
# --storage /shared/dgmrl`). Every key below is optional except steps and grid.
description: the DGMRL paper's protocol (Tables I-III, 5 seeds, 200k steps)
storage: runs/campaigns/paper   # run folders: <storage>/<scenario>/<method>/seed<k>/ (--storage overrides)
committed: checkpoints          # exports of finished runs; a matching one counts as done (`campaign run --reproduce` trains it anyway)
steps: 200000                   # env steps per run (a grid entry may set its own `steps`)
eval_episodes: 200              # held-out test episodes per run, on its best checkpoint
device: auto                    # auto: the GPU a run is given, else the CPU (--device overrides)
resources:                      # what one run needs; the Ray backend places runs by it
  cpus: 2                       # the learner and the SUMO env worker
  gpus: 1                       # used where the cluster has GPUs, ignored where it has none
  memory_gb: 6                  # the replay buffer dominates: ~4 GB at 200k transitions
retries: 3                      # Ray: reruns of a run whose worker or node dies (it resumes from last.pt)
set: {}                         # config overrides for every run (keys of experiments/defaults.yaml)
overrides: {}                   # per method, e.g. {eprl: {sac.lr: 1.0e-4}}: keys dotted as --set takes them, or nested
grid:                           # runs: every method x scenario x seed of each entry
  - methods: [gail, ppo, sac_lstm, eprl, dgmrl]
    scenarios: [left_turn, roundabout_easy, roundabout_medium, roundabout_hard]
    seeds: [0, 1, 2, 3, 4]
  - methods: [dgmrl_gcn, dgmrl_gcn_gru, dgmrl_concat]   # Tables II and III (DGMRL is their STC-DGNN / attention row)
    scenarios: [left_turn, roundabout_hard]
    seeds: [0, 1, 2, 3, 4]
