"""Storage of experience: the replay buffer (off-policy), the rollout with GAE (on-policy), demonstration files."""
