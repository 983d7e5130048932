"""One SAC-KL update against a plain reference of the same losses (eqs. 13-19), written out with
separate backward passes and plain Adam, so that any speed-up of SACKL.update keeps its maths. The
reference's encoders run the plain STC-DGNN step loop and NCHW CNN (tests/helpers/reference_nets.py), so
the fast encoder paths are checked here too."""
import copy

import numpy as np
import pytest
import torch
from conftest import obs_space, random_obs
from helpers.reference_nets import use_reference
from torch import nn

from dgmrl_sumo.agents.prior import ExpertPrior, PriorConfig
from dgmrl_sumo.agents.sac_kl import PRIOR_MEAN, PRIOR_STD, SACKL, SACKLConfig
from dgmrl_sumo.buffers.replay import Batch
from dgmrl_sumo.models import EncoderConfig

SPACE = obs_space(5, 4, 24)
ENCODER = EncoderConfig(modalities="both", graph_encoder="stc_dgnn", fusion="attention", cnn_channels=(4, 8),
                        image_dim=16, graph_hidden=8, attention_heads=2)


def reference_gradients(nets: dict[str, nn.Module], cfg: SACKLConfig, batch: Batch, eps: torch.Tensor,
                        p_mean: torch.Tensor, p_std: torch.Tensor) -> dict[str, dict[str, torch.Tensor]]:
    """The gradients of the losses as the paper writes them, each differentiated on its own:
    {network: {parameter: gradient}} (critic: Q and V losses; actor: the actor loss). With
    actor_encoder "shared" the encoder also takes the gradient of the actor's KL term."""
    enc, q1, q2, v, actor = (nets[k] for k in ("encoder", "q1", "q2", "v", "actor"))
    obs, nxt = batch.obs, batch.next_obs
    with torch.no_grad():
        target = batch.rewards + cfg.gamma * (1 - batch.dones.float()) * nets["v_target"](nets["encoder_target"](nxt))
    feat = enc(obs)
    q_loss = ((q1(feat, batch.actions) - target) ** 2).mean() + ((q2(feat, batch.actions) - target) ** 2).mean()

    mean, std = actor(feat.detach())
    a_pi = (mean + std * eps).clamp(-1.0, 1.0)
    shared = cfg.actor_encoder == "shared"
    mean, std = actor(feat) if shared else (mean, std)
    kl = (0.5 * ((std / p_std) ** 2 + ((mean - p_mean) / p_std) ** 2 - 1 - 2 * torch.log(std / p_std))).sum(-1)
    frozen_q1, frozen_q2 = copy.deepcopy(q1).requires_grad_(False), copy.deepcopy(q2).requires_grad_(False)
    q_pi = torch.min(frozen_q1(feat.detach(), a_pi), frozen_q2(feat.detach(), a_pi))
    v_target = (q_pi - cfg.alpha * kl if cfg.kl_in_value else q_pi).detach()
    v_loss = 0.5 * ((v(feat) - v_target) ** 2).mean()
    actor_loss = (cfg.alpha * kl - q_pi).mean()

    out = {}
    critic_loss = q_loss + v_loss + (cfg.alpha * kl.mean() if shared else 0.0)  # only the encoder sees the KL
    for loss, names in ((critic_loss, ("encoder", "q1", "q2", "v")), (actor_loss, ("actor",))):
        params = [(n, pn, p) for n in names for pn, p in nets[n].named_parameters()]
        grads = torch.autograd.grad(loss, [p for _, _, p in params], allow_unused=True, retain_graph=True)
        for (n, pn, p), g in zip(params, grads):
            out.setdefault(n, {})[pn] = torch.zeros_like(p) if g is None else g
    return out


@pytest.mark.parametrize("kl_in_value,actor_encoder", [(True, "detached"), (False, "detached"), (True, "shared")])
def test_one_update_equals_the_reference(kl_in_value, actor_encoder):
    torch.manual_seed(0)
    prior = ExpertPrior(SPACE, 2, EncoderConfig(modalities="graph", graph_encoder="gcn", graph_hidden=8),
                        PriorConfig(members=2, hidden=(16,)))
    cfg = SACKLConfig(lr=1e-2, alpha=0.5, hidden=(16,), kl_in_value=kl_in_value, tau=0.1, seed=3,
                      actor_encoder=actor_encoder)
    agent = SACKL(SPACE, 2, ENCODER, cfg, prior=prior)
    rng = np.random.default_rng(1)

    def tensors(d):
        return {k: torch.from_numpy(v) for k, v in d.items()}

    batch = Batch(obs=tensors(random_obs(SPACE, 16, rng)), actions=torch.rand(16, 2) * 2 - 1,
                  rewards=torch.from_numpy(rng.normal(size=16).astype(np.float32)),
                  next_obs=tensors(random_obs(SPACE, 16, rng)), dones=torch.from_numpy(rng.random(16) < 0.2))
    p_mean, p_std = prior.distribution(batch.obs)
    batch.extras = {PRIOR_MEAN: p_mean, PRIOR_STD: p_std}
    reference = {k: copy.deepcopy(m) for k, m in agent.nets.items()}
    use_reference(reference["encoder"])
    use_reference(reference["encoder_target"])
    before = {k: copy.deepcopy(m) for k, m in agent.nets.items()}

    torch.manual_seed(7)
    agent.update(batch)
    torch.manual_seed(7)  # the same policy noise: SACKL.update draws it first, with randn_like
    want = reference_gradients(reference, cfg, batch, torch.randn(16, 2), p_mean, p_std)

    for name, grads in want.items():  # the gradients the update stepped with (kept in .grad)
        for pname, param in agent.nets[name].named_parameters():
            got = torch.zeros_like(param) if param.grad is None else param.grad
            torch.testing.assert_close(got, grads[pname], rtol=1e-4, atol=1e-7, msg=f"{name}.{pname}")
        assert any(g.abs().sum() > 0 for g in grads.values()), name
    for online, target in (("encoder", "encoder_target"), ("v", "v_target")):  # polyak, on the new weights
        for new, old, moved in zip(agent.nets[online].parameters(), before[target].parameters(),
                                   agent.nets[target].parameters()):
            torch.testing.assert_close(moved, (1 - cfg.tau) * old + cfg.tau * new)
