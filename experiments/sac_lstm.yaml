# The paper's SAC baseline "without scene understanding": kinematic states of the ego and its
# neighbours over the last steps, encoded by an LSTM; plain SAC (entropy), no expert prior.
family: sac_kl
encoder:
  modalities: kinematic
sac:
  use_prior: false
  alpha: 0.1                # the entropy temperature's initial value (auto_entropy tunes it)
  lr: 3.0e-4
env:
  speed_bonus: 0.01
