method: dgmrl_auto_gate
family: gate
scenario: roundabout_hard
seed: 2
device: cpu
torch_threads: 1
compile: false
total_steps: 50000
n_envs: 1
env:
  density: null
  n_nodes: 10
  radius: 40.0
  tau: 10.0
  max_steps: null
  action_repeat: 1
  speed_bonus: 0.0
encoder:
  modalities: both
  graph_encoder: stc_dgnn
  fusion: attention
  cnn_channels:
  - 16
  - 64
  - 128
  - 256
  image_dim: 128
  graph_hidden: 64
  graph_layers: 2
  attention_heads: 4
  lstm_hidden: 64
  feature_norm: true
sac:
  lr: 5.0e-05
  gamma: 0.99
  tau: 0.005
  batch_size: 32
  buffer_size: 200000
  warmup_steps: 5000
  warmup_policy: random
  pretrain_updates: 0
  pretrain_states: buffer
  demo_kl: 0.0
  residual: false
  updates_per_step: 1
  n_step: 1
  hidden:
  - 256
  - 256
  actor_encoder: detached
  alpha: 0.002
  kl_budget: null
  kl_in_value: true
  use_prior: true
  auto_entropy: true
  target_entropy: null
  alpha_lr: 0.0003
  actor_lr: null
  min_std: 0.01
  grad_clip: null
prior:
  members: 5
  epochs: 8
  batch_size: 64
  lr: 0.0003
  label_noise: 0.02
  demo_episodes: 40
  pushed_episodes: 40
  push_sigma: 2.0
  stopped_episodes: 0
  dagger_rounds: 0
  dagger_episodes: 20
  hidden:
  - 256
  - 256
  min_std: 0.1
  mean_head: linear
  seed: 0
  encoder:
    modalities: both
    graph_encoder: stc_dgnn
    fusion: attention
    cnn_channels:
    - 16
    - 64
    - 128
    - 256
    image_dim: 128
    graph_hidden: 64
    graph_layers: 2
    attention_heads: 4
    lstm_hidden: 64
    feature_norm: true
ppo:
  lr: 0.0003
  rollout_steps: 1024
  epochs: 4
  minibatch_size: 64
  gamma: 0.99
  gae_lambda: 0.95
  clip: 0.2
  entropy_coef: 0.01
  value_coef: 0.5
  max_grad_norm: 0.5
  hidden:
  - 256
  - 256
  init_log_std: -0.5
gail:
  enabled: false
  disc_lr: 0.0003
  disc_epochs: 2
  minibatch_size: 64
  hidden:
  - 256
  - 256
  demo_episodes: 40
  reward: neg_log_one_minus_d
  env_reward_coef: 0.0
gate:
  options:
  - follow
  - stop
  - go
  hold: 5
  heads: 3
  hidden: 256
  override_cost: 0.01
  time_aware: false
  follow_action: auto
  gamma: 0.99
  n_step: 4
  lr: 0.0003
  batch_size: 64
  buffer_size: 20000
  warmup_steps: 5000
  warmup_epsilon: 0.3
  epsilon: 0.1
  updates_per_decision: 2.0
  tau: 0.005
select:
  rule: validation
  every: 10000
  episodes: 50
  starts:
  - 0
  - 200
log:
  window: 20
  checkpoint_every: 5000
