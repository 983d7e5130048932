# The paper's GAIL baseline (gail.yaml) with best.pt chosen on validation traffic, as the gate
# recipe's runs choose theirs (100 deterministic episodes, val reset seeds 0-49 and 200-249, every
# 10,000 steps), instead of the paper's best training window: Table I's baselines under the
# checkpoint rule of dgmrl_gate and eprl_gate (experiments/campaigns/baselines_val.yaml).
extends: [gail, select_validation]
