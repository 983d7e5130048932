# Shared defaults of every method; experiments/<method>.yaml overrides them, `--set key=value` too.
# This file is also the schema: keys not listed here are rejected.
method: ""                # filled in with the method file's name
family: sac_kl            # training loop: sac_kl (DGMRL, EPRL, SAC) | ppo (PPO, GAIL) | gate (a gate over the prior)
scenario: left_turn
seed: 0
device: auto              # auto takes CUDA when present
torch_threads: auto       # learner threads; auto = usable CPUs (max 4). Use 1 when several jobs share a small machine
compile: false            # sac_kl training: torch.compile the graph encoder; the same updates (float tolerance), ~20% less time
                          # per DGMRL update on CPU after ~30-80 s of compiling (docs/benchmarks.md); needs a C++ compiler
total_steps: 200000       # the paper's 200k environment steps
n_envs: 1                 # environment worker processes stepping while the learner updates
env:
  density: null           # null: the scenario's own
  n_nodes: 10
  radius: 40.0
  tau: 10.0
  max_steps: null         # training episodes' step cap; null: the scenario's (evaluation always uses the scenario's)
  action_repeat: 1        # 0.1 s simulation steps per decision (the action is held); frames stay 0.1 s apart
  speed_bonus: 0.0        # reward shaping used by the EPRL code's baselines only (per step, x speed/10)
encoder:
  modalities: both        # both | image | graph | kinematic
  graph_encoder: stc_dgnn # stc_dgnn | gcn | gcn_gru
  fusion: attention       # attention | concat
  cnn_channels: [16, 64, 128, 256]   # EPRL's CNN: k3 s3, then k3 s2 x3, global average pool
  image_dim: 128
  graph_hidden: 64
  graph_layers: 2
  attention_heads: 4
  lstm_hidden: 64
  feature_norm: true      # LayerNorm on the image feature and each node embedding before fusion
sac:
  lr: 5.0e-5              # the paper's learning rate
  gamma: 0.99
  tau: 0.005
  batch_size: 32
  buffer_size: 200000
  warmup_steps: 5000      # simulation steps of warm-up actions before learning (EPRL)
  warmup_policy: random   # random: uniform actions (EPRL) | prior: samples of the expert prior (IBRL-style)
  pretrain_updates: 0     # at the warm-up's end, updates in which the actor only imitates the prior (KL) and the
                          # critics learn as usual: RL starts from the prior's behaviour, not a random actor
  pretrain_states: buffer # where that imitation's KL is taken: buffer (the warm-up's states) | demos (the expert's)
  demo_kl: 0.0            # > 0: every actor loss adds this times KL(pi || prior) on a batch of the expert's
                          # demonstration states (where the expert stops, the prior asks for a stop)
  residual: false          # true: the actor corrects the prior (mean = prior mean + shift, std = prior std x scale,
                          # both zero at the start): RL starts from the prior itself, and acting reads the prior
  updates_per_step: 1      # gradient updates per environment step
  n_step: 1                # the critics' target: an n-step return along the stored episode (1: the paper's one step)
  hidden: [256, 256]
  actor_encoder: detached  # detached: the actor reads the critic's encoder features; shared: and its KL term trains
                           # that encoder too (the Q term stays detached); separate: the actor has its own encoder;
                           # prior: the actor is a copy of the expert prior's first member (its encoder and head)
  alpha: 0.002            # KL weight (EPRL's "value penalty" with fixed alpha)
  kl_budget: null         # a number: tune alpha so that KL(pi || prior) stays near it
  kl_in_value: true       # the KL in V's target (the paper's value penalty); false: actor only (EPRL's tuned variant)
  use_prior: true         # false: plain SAC with entropy regularisation
  auto_entropy: true      # plain SAC only: tune alpha to a target entropy
  target_entropy: null    # plain SAC: the entropy alpha is tuned to; null: -(action size)
  alpha_lr: 3.0e-4        # learning rate of log alpha, when alpha is tuned
  actor_lr: null          # null: lr
  min_std: 0.01
  grad_clip: null
prior:                    # the expert prior: one per scenario, shared by every KL method and seed
  members: 5              # K ensemble members (paper eqs. 11-12)
  epochs: 8               # per round: closed-loop driving, not held-out NLL, decides (see docs/notebook/2026-12-15-expert-prior.md)
  batch_size: 64
  lr: 3.0e-4
  label_noise: 0.02       # EPRL: N(0, 0.1 m/s) on the speed label, clipped to the action box
  demo_episodes: 40       # successful expert episodes on training traffic (exactly this many)
  pushed_episodes: 40     # DART: expert episodes pushed off its speed now and then (recovery states)
  push_sigma: 2.0         # m/s, std of a push's speed offset (a push lasts 1 s, one per ~3 s)
  stopped_episodes: 0     # expert episodes pushed to a standstill now and then (setting off again)
  dagger_rounds: 0        # DAgger: the prior drives, SUMO's driver labels what it visits, refit (off: see docs/notebook/2026-12-15-expert-prior.md)
  dagger_episodes: 20     # episodes the prior drives per round (they measure it, and choose the best round)
  hidden: [256, 256]
  min_std: 0.1            # EPRL: softplus std + 0.1 per member
  mean_head: linear       # linear (EPRL) | tanh
  seed: 0                 # the prior's own seed (shared by runs of every seed)
  encoder:                # the prior's scene encoder (independent of the policy's `encoder`)
    modalities: both
    graph_encoder: gcn
    fusion: attention
    cnn_channels: [16, 64, 128, 256]
    image_dim: 128
    graph_hidden: 64
    graph_layers: 2
    attention_heads: 4
    lstm_hidden: 64
    feature_norm: true
ppo:                      # family ppo (PPO, GAIL); EPRL-code / CleanRL-style defaults
  lr: 3.0e-4
  rollout_steps: 1024     # env steps per env between updates (a rollout = rollout_steps x n_envs)
  epochs: 4               # passes over each rollout
  minibatch_size: 64
  gamma: 0.99
  gae_lambda: 0.95
  clip: 0.2               # clipped surrogate: ratio in [1 - clip, 1 + clip]
  entropy_coef: 0.01      # entropy bonus
  value_coef: 0.5
  max_grad_norm: 0.5
  hidden: [256, 256]      # actor-mean and critic MLPs on the shared encoder's feature (tanh)
  init_log_std: -0.5      # state-independent log-std of the Gaussian policy, initial value
gail:                     # GAIL: PPO on a discriminator's reward (family ppo, enabled: true)
  enabled: false
  disc_lr: 3.0e-4
  disc_epochs: 2          # passes of the discriminator over each rollout
  minibatch_size: 64      # policy pairs per minibatch (plus as many expert pairs)
  hidden: [256, 256]
  demo_episodes: 40       # expert episodes (the same data/<scenario>/demos_expert.npz as the prior)
  reward: neg_log_one_minus_d  # -log(1 - D) >= 0 (default) | log_d: log D <= 0
  env_reward_coef: 0.0    # weight of the env's +1/-1 reward added to the GAIL reward (0: pure GAIL)
gate:                     # family gate: a double DQN over options on the frozen expert prior's features
  options: [follow, stop] # follow (the prior drives) first; stop (target speed 0) and go (full speed) hold the lane
  hold: 5                 # simulation steps of 0.1 s each decision's option is kept
  heads: 3                # gates learnt side by side; with more than one the prior is overridden only where all agree
  hidden: 256             # width of each head's two hidden layers
  override_cost: 0.01     # subtracted from the learned reward of every decision that overrides the prior
  time_aware: false       # true: the gate also sees the share of the episode left and its run of overrides
  follow_action: mixture_mean  # what follow drives: mixture_mean (eq. 11) | slowest_member (its speed the lowest member's) | auto (whichever the prior alone drives better on validation; the run's follow_action.json)
  gamma: 0.99             # per simulation step (gamma^steps per option)
  n_step: 4               # options per target
  lr: 3.0e-4
  batch_size: 64          # per head
  buffer_size: 20000      # decisions kept
  warmup_steps: 5000      # simulation steps before the first update
  warmup_epsilon: 0.3     # exploration during the warm-up (epsilon-greedy over options)
  epsilon: 0.1            # exploration after it
  updates_per_decision: 2.0
  tau: 0.005              # Polyak rate of the target heads
select:                   # which checkpoint is best.pt
  rule: train_window      # train_window: the paper's (best mean training return over log.window episodes)
                          # validation: deterministic episodes on the scenario's val seeds (never test)
  every: 5000             # validation: simulation steps between evaluations (plus one at the start and the end)
  episodes: 50            # validation: episodes per evaluation and block (val reset seeds start .. start+episodes-1)
  starts: [0]             # validation: the first reset seed of each block (e.g. [0, 200]: two blocks)
log:
  window: 20              # success rate over the last N episodes, as the paper's curves
  checkpoint_every: 5000  # env steps between last.pt writes
