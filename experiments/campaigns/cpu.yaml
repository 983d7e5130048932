# The CPU protocol: the paper's methods and evaluation on a budget a 2-core machine can give
# (about 15-18 h in all): 50k env steps for every method, seed 0, plus seeds 1 and 2 of DGMRL and
# EPRL on roundabout_hard, where the paper's claim is sharpest. 30 runs.
#   make campaign CAMPAIGN=cpu PARALLEL=2     (or: python -m dgmrl_sumo campaign run cpu --parallel 2)
# Keys as in paper.yaml.
description: CPU protocol (Tables I-III at 50k steps; 3 seeds of DGMRL and EPRL on roundabout_hard)
storage: runs/campaigns/cpu
steps: 50000
eval_episodes: 200
device: auto
resources:
  cpus: 1
  gpus: 0
  memory_gb: 2                  # ~1 GB of replay buffer at 50k transitions
retries: 3
set:                            # torch_threads is left to the runner: the machine's CPUs / --parallel
  compile: true                 # 5-15% more env steps/s for the STC-DGNN methods (docs/benchmarks.md); runs from
                                # before it (left_turn dgmrl and eprl, roundabout_hard eprl) ran without
overrides: {}
grid:
  - methods: [gail, ppo, sac_lstm, eprl, dgmrl]                # Table I
    scenarios: [left_turn, roundabout_easy, roundabout_medium, roundabout_hard]
    seeds: [0]
  - methods: [dgmrl_gcn, dgmrl_gcn_gru, dgmrl_concat]          # Tables II and III
    scenarios: [left_turn, roundabout_hard]
    seeds: [0]
  - methods: [dgmrl, eprl]                                     # mean and spread over three seeds
    scenarios: [roundabout_hard]
    seeds: [1, 2]
