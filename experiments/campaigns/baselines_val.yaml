# Table I's baselines (GAIL, PPO, SAC) with best.pt chosen on validation traffic, as dgmrl_gate
# and eprl_gate choose theirs (gail_val, ppo_val, sac_lstm_val), so that the table compares like
# with like: seed 0 on every scenario, 50k steps, as cpu.yaml's baselines. Each run takes about
# 20-30 min on one core (training 7-10 min, six validation evaluations of 100 episodes, 200 test
# episodes); 12 runs.
#   make campaign CAMPAIGN=baselines_val PARALLEL=2
# Keys as in paper.yaml.
description: GAIL, PPO and SAC with validation-chosen checkpoints, seed 0 on every scenario (50k steps)
storage: runs/campaigns/baselines_val
committed: checkpoints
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
  - methods: [gail_val, ppo_val, sac_lstm_val]
    scenarios: [left_turn, roundabout_easy, roundabout_medium, roundabout_hard]
    seeds: [0]
