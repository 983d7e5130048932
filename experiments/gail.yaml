# The paper's GAIL baseline (ref [34]): a discriminator D(s, a) on the BEV image (CNN) and the
# executed action, trained against the expert demonstrations (data/<scenario>/demos_expert.npz,
# recorded on demand); PPO (the ppo: block) maximises r = -log(1 - D(s, a)) (gail.reward).
# The env's +1/-1 reward is not used (gail.env_reward_coef 0); the speed bonus of the EPRL code's
# baselines is: 0.01 x ego speed / 10 m/s per step, as ppo.yaml and sac_lstm.yaml.
family: ppo
encoder:
  modalities: image
env:
  speed_bonus: 0.01
gail:
  enabled: true
