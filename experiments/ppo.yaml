# The paper's PPO baseline (ref [35]): PPO with the CNN on the BEV image (EPRL's CNN, no graph),
# clipped objective, GAE, entropy bonus; hyper-parameters in the ppo: block of defaults.yaml.
# Reward shaping as the EPRL code's baselines (and sac_lstm.yaml): a speed bonus of
# 0.01 x ego speed / 10 m/s per step on top of the +1 goal / -1 collision reward.
family: ppo
encoder:
  modalities: image
env:
  speed_bonus: 0.01
