"""ExpertPrior: NLL fitting, ensemble uncertainty off-distribution, save/load."""

import numpy as np
import pytest
import torch
from conftest import obs_space

from dgmrl_sumo.agents import ExpertPrior, PriorConfig
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import EncoderConfig

N, F = 4, 3
SPACE = obs_space(N, F, 12)
# no LayerNorm: it bounds the embedding, so members extrapolate alike on this 1-node graph
ENC = EncoderConfig(modalities="graph", graph_encoder="gcn", graph_hidden=16, feature_norm=False)




def synthetic(n, rng, lo, hi):
    """Only the ego is a real node; its features are uniform in [lo, hi] and the expert action
    is a linear function of them (no clipping inside the training range)."""
    mask = np.zeros((n, 7, N), np.float32)
    mask[:, :, 0] = 1
    x = rng.uniform(lo, hi, (n, 7, N, F)).astype(np.float32) * mask[..., None]
    ego = x[:, -1, 0]
    actions = np.stack([ego[:, 0] - 0.15, 2 * ego[:, 1] - 0.3], 1).astype(np.float32)
    return {
        "bev": np.zeros((n, 9, 12, 12), np.uint8),
        "node_features": x,
        "adjacency": np.zeros((n, 7, N, N), np.float32),
        "node_mask": mask,
        "actions": actions,
    }


@pytest.fixture(scope="module")
def fitted():
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    data = synthetic(600, rng, 0.0, 0.3)
    # low label noise / std floor: with EPRL's 0.1/0.1 the floor dominates on this easy task
    cfg = PriorConfig(members=5, hidden=(64, 64), lr=2e-3, batch_size=64, label_noise=0.02,
                      min_std=0.02, seed=0)
    prior = ExpertPrior(SPACE, 2, ENC, cfg)
    before = prior.nll({k: torch.from_numpy(v) for k, v in data.items()}, np.arange(600))[0]
    calls = []
    metrics = prior.fit(data, epochs=20, val_fraction=0.2,
                        progress=lambda m, e, loss: calls.append((m, e, loss)))
    return prior, data, metrics, before, calls


def test_fit_lowers_nll_and_reports(fitted):
    prior, data, m, before, calls = fitted
    assert m["n_val"] == 120 and m["n_train"] == 480
    assert len(calls) == 5 * 20 and [c[0] for c in calls[::20]] == [0, 1, 2, 3, 4]
    assert m["val_nll"] < before - 3.0
    assert m["train_nll"] < before - 3.0
    assert all(h[-1] < h[0] for h in m["history"])  # every member learned
    # the mean predicts the expert action (held-out error well below the label spread)
    mean, std = prior.distribution({k: v[:200] for k, v in data.items()})
    err = np.abs(mean.numpy() - data["actions"][:200]).mean()
    assert err < 0.05
    assert torch.all(std >= 0.02)  # the per-member std floor


def test_members_differ_and_std_grows_off_distribution(fitted):
    prior, *_ = fitted
    rng = np.random.default_rng(1)
    inside = synthetic(300, rng, 0.0, 0.3)
    outside = synthetic(300, rng, 0.7, 1.0)
    t = lambda d: {k: torch.from_numpy(v) for k, v in d.items()}  # noqa: E731
    with torch.no_grad():
        m_in, _ = prior.member_distributions(t(inside))
        m_out, _ = prior.member_distributions(t(outside))
    spread_in = m_in.std(0).mean().item()
    spread_out = m_out.std(0).mean().item()
    assert spread_out > 2 * spread_in  # members disagree where there was no data
    _, std_in = prior.distribution(inside)
    _, std_out = prior.distribution(outside)
    assert std_out.mean() > 1.2 * std_in.mean()  # ... so the mixture (eq. 12) widens there


def test_act_and_save_load_round_trip(fitted, tmp_path):
    prior, data, m, *_ = fitted
    obs = {k: v[:16] for k, v in data.items() if k != "actions"}
    a = prior.act(obs, deterministic=True)
    assert a.shape == (16, 2) and np.abs(a).max() <= 1
    assert prior.act({k: v[0] for k, v in obs.items()}).shape == (2,)
    g1, g2 = torch.Generator().manual_seed(3), torch.Generator().manual_seed(3)
    s = prior.act(obs, deterministic=False, generator=g1)
    assert not np.allclose(s, a)
    path = tmp_path / "sub" / "prior.pt"
    prior.save(path)
    assert sorted(p.name for p in path.parent.iterdir()) == ["prior.pt"]  # no tmp left over
    loaded = ExpertPrior.load(path)
    np.testing.assert_array_equal(loaded.act(obs, deterministic=True), a)
    np.testing.assert_array_equal(loaded.act(obs, deterministic=False, generator=g2), s)
    assert loaded.fit_metrics["val_nll"] == pytest.approx(m["val_nll"])
    assert loaded.cfg == prior.cfg and loaded.encoder_cfg == prior.encoder_cfg


def test_members_have_own_seeds_and_bad_inputs(tmp_path):
    prior = ExpertPrior(SPACE, 2, ENC, PriorConfig(members=3, hidden=(8,)))
    w = [next(m.parameters()).detach() for m in prior.members]
    assert not torch.equal(w[0], w[1]) and not torch.equal(w[1], w[2])
    again = ExpertPrior(SPACE, 2, ENC, PriorConfig(members=3, hidden=(8,)))
    assert torch.equal(next(again.members[0].parameters()), w[0])  # seeded, reproducible
    data = synthetic(10, np.random.default_rng(0), 0, 1)
    with pytest.raises(UserInputError, match="missing keys"):
        prior.fit({k: v for k, v in data.items() if k != "actions"}, epochs=1)
    with pytest.raises(UserInputError, match="node_features"):
        prior.fit({**data, "node_features": data["node_features"][:, :3]}, epochs=1)
    with pytest.raises(UserInputError, match="no such file"):
        ExpertPrior.load(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(UserInputError, match="bad.pt"):
        ExpertPrior.load(bad)


def test_mean_heads_linear_residual_and_old_tanh_files(tmp_path):
    """linear reaches the box's edge (most expert labels sit there); residual adds the ego's current
    speed; a file saved before mean_head existed keeps its tanh means."""
    rng = np.random.default_rng(0)
    obs = synthetic(8, rng, 0.0, 1.0)
    obs["node_features"][:, -1, 0, 2] = np.linspace(0.0, 2 / 3, 8)  # speed feature: 0 .. 10 m/s
    nets = {}
    for head in ("linear", "residual", "tanh"):
        prior = ExpertPrior(SPACE, 2, ENC, PriorConfig(members=1, hidden=(8,), mean_head=head))
        with torch.no_grad():
            out = prior.members[0].head.out
            out.weight.zero_()
            out.bias.copy_(torch.tensor([3.0, 0.0, 0.0, 0.0]))  # mean (3, 0) before any bound
        nets[head] = prior
    mean = {h: p.distribution(obs)[0].numpy() for h, p in nets.items()}
    np.testing.assert_allclose(mean["linear"][:, 0], 3.0)
    np.testing.assert_allclose(mean["tanh"][:, 0], np.tanh(3.0), rtol=1e-6)
    # residual: current speed 0 .. 10 m/s is action -1 .. 1, plus the head's 3
    np.testing.assert_allclose(mean["residual"][:, 0], np.linspace(-1, 1, 8) + 3.0, rtol=1e-5)
    np.testing.assert_allclose(nets["linear"].act(obs)[:, 0], 1.0)  # acting clips to the box
    # files from before mean_head: tanh
    path = tmp_path / "old.pt"
    nets["tanh"].save(path)
    ck = torch.load(path, weights_only=True)
    ck["config"].pop("mean_head")
    torch.save(ck, path)
    np.testing.assert_allclose(ExpertPrior.load(path).distribution(obs)[0].numpy(), mean["tanh"], rtol=1e-6)
    with pytest.raises(UserInputError, match="prior.mean_head"):
        PriorConfig(mean_head="sigmoid")
