"""Tests of the neural-network modules: encoders, STC-DGNN, fusion, heads, config."""

import copy
import itertools

import numpy as np
import pytest
import torch
import yaml
from helpers import ROOT
from helpers.reference_nets import reference_bev_cnn, reference_stc_dgnn, use_reference

from dgmrl_sumo.agents.common import load_checkpoint
from dgmrl_sumo.agents.sac_kl import SACKL
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.models import (
    STCDGNN,
    CrossAttentionFusion,
    EncoderConfig,
    EvolvingWeight,
    GaussianPolicyHead,
    QHead,
    VHead,
    build_encoder,
    mlp,
    normalized_adjacency,
)
from dgmrl_sumo.perf.update import random_obs

T, N, F = 7, 10, 8
ATOL = 1e-5

# Every distinct encoder: (modalities, graph_encoder, fusion).
VARIANTS = (
    [("both", g, f) for g, f in itertools.product(("stc_dgnn", "gcn", "gcn_gru"), ("attention", "concat"))]
    + [("image", "stc_dgnn", "attention")]
    + [("graph", g, "attention") for g in ("stc_dgnn", "gcn", "gcn_gru")]
    + [("kinematic", "stc_dgnn", "attention")]
)
GRAPH_VARIANTS = [v for v in VARIANTS if v[0] in ("both", "graph")]


def ids(v):
    return "/".join(v)


def make_obs(batch=3, n=N, n_real=(6, 4, 1), seed=0):
    """Random observation; sample k has n_real[k] real nodes (node 0 = ego) at every step,
    except that in sample 0 node 5 appears only from step 3 on."""
    g = torch.Generator().manual_seed(seed)
    mask = torch.zeros(batch, T, n)
    for k in range(batch):
        mask[k, :, : n_real[k % len(n_real)]] = 1.0
    mask[0, :3, 5] = 0.0
    x = torch.rand(batch, T, n, F, generator=g)
    dist = torch.rand(batch, T, n, n, generator=g) * 40
    adj = torch.exp(-(dist + dist.transpose(-1, -2)) / 2 / 10.0)
    adj = adj * mask[..., :, None] * mask[..., None, :]
    adj = adj * (1 - torch.eye(n))
    x = x * mask[..., None]
    bev = torch.randint(0, 256, (batch, 9, 80, 80), dtype=torch.uint8, generator=g)
    return {"bev": bev, "node_features": x, "adjacency": adj, "node_mask": mask}


def encoder_for(variant, n_nodes=N, seed=0):
    """An encoder whose parameters are moved off their initial values (e.g. LayerNorm bias != 0),
    like a trained one."""
    torch.manual_seed(seed)
    m, g, f = variant
    enc = build_encoder(EncoderConfig(modalities=m, graph_encoder=g, fusion=f), F, n_nodes).eval()
    with torch.no_grad():
        for p in enc.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    return enc


def pad_with_garbage(obs, extra, seed=1):
    """Append `extra` padded node slots holding garbage features and edges (also to real nodes)."""
    g = torch.Generator().manual_seed(seed)
    b, t, n, f = obs["node_features"].shape
    m = n + extra
    x = torch.rand(b, t, m, f, generator=g) * 100 - 50
    x[:, :, :n] = obs["node_features"]
    adj = torch.rand(b, t, m, m, generator=g) * 5
    adj[:, :, :n, :n] = obs["adjacency"]
    x[:, :, -1, 0] = float("nan")  # even non-finite padding must not leak
    adj[:, :, -1, 0] = adj[:, :, 0, -1] = float("inf")
    mask = torch.zeros(b, t, m)
    mask[:, :, :n] = obs["node_mask"]
    return {**obs, "node_features": x, "adjacency": adj, "node_mask": mask}


def garble_existing_padding(obs, seed=2):
    """Garbage in the already padded slots (features and adjacency rows/cols)."""
    g = torch.Generator().manual_seed(seed)
    pad = obs["node_mask"] < 0.5
    x = torch.where(pad[..., None], torch.rand(obs["node_features"].shape, generator=g) * 9, obs["node_features"])
    pair_pad = pad[..., :, None] | pad[..., None, :]
    adj = torch.where(pair_pad, torch.rand(obs["adjacency"].shape, generator=g) * 3, obs["adjacency"])
    return {**obs, "node_features": x, "adjacency": adj}


def permute_nodes(obs, perm):
    """Reorder node slots (same permutation at every step)."""
    return {
        **obs,
        "node_features": obs["node_features"][:, :, perm],
        "adjacency": obs["adjacency"][:, :, perm][:, :, :, perm],
        "node_mask": obs["node_mask"][:, :, perm],
    }


# ---------------------------------------------------------------- shapes


@pytest.mark.parametrize("variant", VARIANTS, ids=ids)
def test_output_shape_and_dim(variant):
    enc = encoder_for(variant)
    obs = make_obs()
    out = enc({k: obs[k] for k in enc.obs_keys})  # only the keys it declares
    assert out.shape == (3, enc.out_dim)
    assert torch.isfinite(out).all()


def test_out_dims_follow_config():
    def dim(**kw):
        return build_encoder(EncoderConfig(**kw), F, N).out_dim

    assert dim(modalities="image", image_dim=96, attention_heads=4) == 96
    assert dim(modalities="graph", graph_hidden=32) == 64
    assert dim(modalities="kinematic", lstm_hidden=48) == 48
    assert dim(modalities="both", fusion="attention", image_dim=128) == 256
    assert dim(modalities="both", fusion="concat", image_dim=128, graph_hidden=64) == 256
    assert dim(modalities="both", fusion="concat", image_dim=64, graph_hidden=16) == 96


def test_graph_encoder_outputs_node_embeddings():
    obs = make_obs()
    for kind in ("stc_dgnn", "gcn", "gcn_gru"):
        enc = encoder_for(("graph", kind, "attention"))
        h = enc.graph(obs["node_features"], obs["adjacency"], obs["node_mask"])
        assert h.shape == (3, N, 64)
        # padded nodes of the last step have exactly zero embeddings
        assert (h[obs["node_mask"][:, -1] == 0] == 0).all()


def test_feature_norm_balances_modalities():
    obs = make_obs()
    torch.manual_seed(0)
    on = build_encoder(EncoderConfig(fusion="concat"), F, N)
    torch.manual_seed(0)
    off = build_encoder(EncoderConfig(fusion="concat", feature_norm=False), F, N)
    assert isinstance(off.image_norm, torch.nn.Identity) and isinstance(off.node_norm, torch.nn.Identity)
    with torch.no_grad():
        y = on(obs)
        torch.testing.assert_close(y[:, :128].mean(-1), torch.zeros(3), atol=1e-4, rtol=0)
        torch.testing.assert_close(y[:, :128].std(-1, unbiased=False), torch.ones(3), atol=0.05, rtol=0)
        torch.testing.assert_close(
            y[:, 128:192], on.node_norm(on.graph(obs["node_features"], obs["adjacency"], obs["node_mask"]))[:, 0]
        )
        assert off(obs).shape == y.shape


def test_image_encoder_only_needs_bev_and_rejects_float():
    enc = encoder_for(("image", "stc_dgnn", "attention"))
    assert enc.obs_keys == ("bev",)
    bev = make_obs()["bev"]
    assert enc({"bev": bev}).shape == (3, 128)
    with pytest.raises(TypeError):
        enc({"bev": bev.float()})


# ---------------------------------------------------------------- padding invariance


@pytest.mark.parametrize("variant", [v for v in VARIANTS if v[0] != "kinematic"], ids=ids)
def test_extra_padded_nodes_do_not_change_output(variant):
    enc = encoder_for(variant)
    obs = make_obs()
    with torch.no_grad():
        ref = enc(obs)
        padded = enc(pad_with_garbage(obs, extra=5))
        garbled = enc(garble_existing_padding(obs))
    torch.testing.assert_close(padded, ref, atol=ATOL, rtol=1e-5)
    torch.testing.assert_close(garbled, ref, atol=ATOL, rtol=1e-5)


def test_kinematic_padding_and_slot_limit():
    enc = encoder_for(("kinematic", "stc_dgnn", "attention"), n_nodes=N + 5)
    obs = make_obs()
    with torch.no_grad():
        ref = enc(obs)  # N slots, zero padded to N + 5 inside
        padded = enc(pad_with_garbage(obs, extra=5))
        garbled = enc(garble_existing_padding(obs))
    torch.testing.assert_close(padded, ref, atol=ATOL, rtol=1e-5)
    torch.testing.assert_close(garbled, ref, atol=ATOL, rtol=1e-5)
    with pytest.raises(ValueError):
        enc(pad_with_garbage(obs, extra=6))


def test_stc_dgnn_weights_ignore_padding():
    torch.manual_seed(0)
    net = STCDGNN(F, 64)
    obs = make_obs()
    big = pad_with_garbage(obs, extra=4)
    with torch.no_grad():
        _, w_ref = net(obs["node_features"], obs["adjacency"], obs["node_mask"], return_weights=True)
        _, w_big = net(big["node_features"], big["adjacency"], big["node_mask"], return_weights=True)
    for a, b in zip(w_ref, w_big):
        torch.testing.assert_close(a, b, atol=ATOL, rtol=1e-5)


def test_cross_attention_ignores_padded_keys():
    torch.manual_seed(0)
    fusion = CrossAttentionFusion(32, 16, heads=4).eval()
    image = torch.randn(2, 32)
    nodes = torch.randn(2, 6, 16)
    mask = torch.tensor([[1, 1, 1, 0, 0, 0], [1, 0, 0, 0, 0, 0]], dtype=torch.bool)
    garbage = nodes.clone()
    garbage[~mask] = 1000.0
    with torch.no_grad():
        a = fusion(image, nodes, mask)
        b = fusion(image, garbage, mask)
        c = fusion(image, nodes[:, :3], mask[:, :3])
    torch.testing.assert_close(a, b)
    torch.testing.assert_close(a, c, atol=ATOL, rtol=1e-5)
    assert a.shape == (2, 64)
    torch.testing.assert_close(a[:, :32], image)  # concat(image, attended)


def test_graph_without_real_nodes_is_finite():
    obs = make_obs()
    obs["node_mask"] = torch.zeros_like(obs["node_mask"])
    for variant in VARIANTS:
        with torch.no_grad():
            assert torch.isfinite(encoder_for(variant)(obs)).all(), variant


# ---------------------------------------------------------------- permutation invariance


@pytest.mark.parametrize("variant", GRAPH_VARIANTS, ids=ids)
def test_permuting_non_ego_nodes(variant):
    enc = encoder_for(variant)
    obs = make_obs()
    perm = torch.tensor([0, 7, 3, 9, 1, 5, 2, 8, 4, 6])  # ego stays at 0
    pobs = permute_nodes(obs, perm)
    with torch.no_grad():
        out, pout = enc(obs), enc(pobs)
        h = enc.graph(obs["node_features"], obs["adjacency"], obs["node_mask"])
        ph = enc.graph(pobs["node_features"], pobs["adjacency"], pobs["node_mask"])
    torch.testing.assert_close(pout, out, atol=ATOL, rtol=1e-5)
    torch.testing.assert_close(ph[:, 0], h[:, 0], atol=ATOL, rtol=1e-5)  # ego embedding
    torch.testing.assert_close(ph, h[:, perm], atol=ATOL, rtol=1e-5)  # equivariance


def permute_nodes_per_step(obs, perms):
    """Reorder node slots with a different permutation at each of the T steps."""
    out = {k: v.clone() for k, v in obs.items()}
    for t, perm in enumerate(perms):
        out["node_features"][:, t] = obs["node_features"][:, t][:, perm]
        out["adjacency"][:, t] = obs["adjacency"][:, t][:, perm][:, :, perm]
        out["node_mask"][:, t] = obs["node_mask"][:, t][:, perm]
    return out


def test_stc_dgnn_is_invariant_to_slot_order_per_step():
    """Slots follow vehicle identity (the env) instead of nearest-first order at every step: the two
    layouts differ by a different permutation per snapshot, which STC-DGNN must not notice."""
    enc = encoder_for(("both", "stc_dgnn", "attention"))
    obs = make_obs()
    g = torch.Generator().manual_seed(5)
    perms = [torch.cat([torch.zeros(1, dtype=torch.long), 1 + torch.randperm(N - 1, generator=g)]) for _ in range(T)]
    with torch.no_grad():
        torch.testing.assert_close(enc(permute_nodes_per_step(obs, perms)), enc(obs), atol=ATOL, rtol=1e-5)
        # the recurrent ablation does see a per-step reordering (the check above is not vacuous)
        gru = encoder_for(("both", "gcn_gru", "attention"))
        assert not torch.allclose(gru(permute_nodes_per_step(obs, perms)), gru(obs), atol=ATOL)


def test_permutation_sanity_check_can_fail():
    """The kinematic baseline is order dependent by design: the comparison above is not vacuous."""
    enc = encoder_for(("kinematic", "stc_dgnn", "attention"))
    obs = make_obs()
    perm = torch.tensor([0, 2, 1, 3, 4, 5, 6, 7, 8, 9])
    with torch.no_grad():
        assert not torch.allclose(enc(obs), enc(permute_nodes(obs, perm)), atol=ATOL)


# ---------------------------------------------------------------- STC-DGNN evolution


def test_evolved_weights_vary_over_time_and_with_the_graph():
    torch.manual_seed(0)
    net = STCDGNN(F, 64)
    obs = make_obs()
    x, adj, mask = obs["node_features"], obs["adjacency"], obs["node_mask"]
    with torch.no_grad():
        h, weights = net(x, adj, mask, return_weights=True)
    assert [w.shape for w in weights] == [(3, T, F, 64), (3, T, 64, 64)]
    assert h.shape == (3, N, 64)
    for layer, w in zip(net.weights, weights):
        steps = (w[:, 1:] - w[:, :-1]).abs().amax(dim=(2, 3))
        assert (steps > 1e-3).all()  # each step changes every sample's weights
        assert (w[:, 0] - layer.w0).abs().amax() > 1e-3  # W_1 evolved from W_0
        assert not torch.allclose(w[0], w[2])  # per-sample: different graphs, different W

    # change the graph of sample 0 at step 3 only: weights before step 3 stay, from 3 on change
    adj2, x2 = adj.clone(), x.clone()
    adj2[0, 3, 0, 1] = adj2[0, 3, 1, 0] = 0.99
    x2[0, 3, 2] += 0.3
    with torch.no_grad():
        _, weights2 = net(x2, adj2, mask, return_weights=True)
    for depth, (w, w2) in enumerate(zip(weights, weights2)):
        torch.testing.assert_close(w2[:, :3], w[:, :3])
        torch.testing.assert_close(w2[1:], w[1:])  # other samples untouched
        assert (w2[0, 3:] - w[0, 3:]).abs().amax() > 1e-4, depth
    # the node embeddings (last step) change too, although the last snapshot is the same
    with torch.no_grad():
        h2 = net(x2, adj2, mask)
    assert (h2[0] - h[0]).abs().max() > 1e-5


def test_evolving_weight_matches_torch_gru():
    torch.manual_seed(0)
    ew = EvolvingWeight(16, 24)
    h = torch.randn(3, T, 5, 16)
    mask = torch.rand(3, T, 5) > 0.3
    cell = torch.nn.GRUCell(24, 24)
    with torch.no_grad():
        for name in ("weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            getattr(cell, name).copy_(getattr(ew, name))
        w = ew(h, mask)
        z = ew.summarize(h, mask)
        state = ew.w0.expand(3, 16, 24).reshape(-1, 24)
        ref = []
        for t in range(T):
            state = cell(z[:, t].reshape(-1, 24), state)  # rows of W are the GRU batch
            ref.append(state.view(3, 16, 24))
    torch.testing.assert_close(w, torch.stack(ref, 1), atol=1e-5, rtol=1e-5)


def test_evolving_weight_gradients_match_torch_gru():
    """Gradients through the one GRU call equal autograd through a GRU cell per snapshot."""
    torch.manual_seed(1)
    ew = EvolvingWeight(6, 5).double()
    h = torch.randn(2, T, 4, 6, dtype=torch.float64, requires_grad=True)
    mask = torch.rand(2, T, 4) > 0.3
    mask[:, :, 0] = True
    upstream = torch.randn(2, T, 6, 5, dtype=torch.float64)  # a loss that reads every step

    (ew(h, mask) * upstream).sum().backward()
    got = {name: p.grad.clone() for name, p in ew.named_parameters()}
    got_h = h.grad.clone()

    ew.zero_grad()
    h.grad = None
    z = ew.summarize(h, mask)
    state = ew.w0.expand(2, 6, 5).reshape(-1, 5)
    loss = 0.0
    for t in range(T):
        state = torch._VF.gru_cell(z[:, t].reshape(-1, 5), state, ew.weight_ih, ew.weight_hh,
                                   ew.bias_ih, ew.bias_hh)
        loss = loss + (state.view(2, 6, 5) * upstream[:, t]).sum()
    loss.backward()
    for name, p in ew.named_parameters():
        torch.testing.assert_close(got[name], p.grad, msg=name)
    torch.testing.assert_close(got_h, h.grad)


def test_stc_dgnn_equals_the_step_loop():
    """The fused, time-major STC-DGNN against eqs. 3-4 step by step (tests/helpers/reference_nets.py):
    embeddings, evolved weights and every parameter's gradient (float32; the float64 check of the
    GRU call alone is above)."""
    torch.manual_seed(2)
    net = STCDGNN(F, 64)
    obs = make_obs(batch=4, n_real=(6, 4, 1, 10))
    x, adj, mask = obs["node_features"], obs["adjacency"], obs["node_mask"]
    upstream = torch.randn(4, N, 64)
    tol = {"rtol": 1e-4, "atol": 1e-5}

    def run(forward):
        net.zero_grad()
        h, weights = forward(x, adj, mask, return_weights=True)
        (h * upstream).sum().backward()
        return h.detach(), [w.detach() for w in weights], {n: p.grad.clone() for n, p in net.named_parameters()}

    h, weights, grads = run(net)
    h_ref, weights_ref, grads_ref = run(lambda *a, **kw: reference_stc_dgnn(net, *a, **kw))
    torch.testing.assert_close(h, h_ref, **tol)
    for w, w_ref in zip(weights, weights_ref, strict=True):
        torch.testing.assert_close(w, w_ref, **tol)
    for name, g in grads.items():
        assert g.abs().sum() > 0, name
        torch.testing.assert_close(g, grads_ref[name], msg=name, **tol)


def test_bev_cnn_runs_channels_last_and_equals_the_nchw_reference():
    """The BEV is cast once, straight into the convolutions' channels-last layout; outputs and
    gradients equal the CNN on the plain NCHW float image."""
    enc = encoder_for(("image", "stc_dgnn", "attention")).train()
    bev = make_obs()["bev"]
    seen = []
    hook = enc.cnn.convs[0].register_forward_pre_hook(
        lambda _, args: seen.append(args[0].is_contiguous(memory_format=torch.channels_last)))
    upstream = torch.randn(3, 128)

    def run(forward):
        enc.zero_grad()
        out = forward(bev)
        (out * upstream).sum().backward()
        return out.detach(), {n: p.grad.clone() for n, p in enc.cnn.named_parameters()}

    out, grads = run(enc.cnn)
    hook.remove()
    out_ref, grads_ref = run(lambda b: reference_bev_cnn(enc.cnn, b))
    assert seen == [True]
    torch.testing.assert_close(out, out_ref, rtol=1e-4, atol=1e-5)
    for name, g in grads.items():
        torch.testing.assert_close(g, grads_ref[name], rtol=1e-4, atol=1e-5, msg=name)


CHECKPOINT = ROOT / "checkpoints/left_turn/dgmrl/seed0/checkpoints/best.pt"


@pytest.mark.skipif(not CHECKPOINT.is_file(), reason="the committed DGMRL checkpoint is not in this checkout")
def test_committed_dgmrl_checkpoint_acts_as_with_the_step_loop():
    """A checkpoint trained before the fused GRU loads unchanged (strict state dict) and gives the
    same features and actions as the reference forwards."""
    agent = SACKL.from_state_dict(load_checkpoint(CHECKPOINT)["agent"])  # acting only: no prior needed
    assert agent.encoder_cfg.graph_encoder == "stc_dgnn" and agent.encoder_cfg.modalities == "both"
    obs = random_obs(agent.spec, 8, np.random.default_rng(0))
    tensors = {k: torch.from_numpy(v) for k, v in obs.items()}
    graph_in = (tensors["node_features"], tensors["adjacency"], tensors["node_mask"])
    with torch.no_grad():
        torch.testing.assert_close(agent.encoder.graph(*graph_in), reference_stc_dgnn(agent.encoder.graph, *graph_in),
                                   rtol=1e-4, atol=1e-5)
        feat = agent.encoder(tensors)
        actions = agent.act(obs, deterministic=True)
        use_reference(agent.encoder)
        feat_ref = agent.encoder(tensors)
        actions_ref = agent.act(obs, deterministic=True)
    torch.testing.assert_close(feat, feat_ref, rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(actions, actions_ref, rtol=0, atol=1e-5)
    assert np.abs(actions).max() > 1e-3  # not a vacuous comparison of zeros


def test_summary_is_masked_attention_pooling():
    torch.manual_seed(0)
    ew = EvolvingWeight(4, 3)
    h = torch.randn(2, 5, 4)
    mask = torch.tensor([[1, 1, 0, 1, 0], [1, 0, 0, 0, 0]], dtype=torch.bool)
    with torch.no_grad():
        p = ew.pool(h, mask)
        z = ew.summarize(h, mask)
    torch.testing.assert_close(p.sum(-2), torch.ones(2, 3))  # weights over real nodes sum to 1
    assert (p[~mask] == 0).all()
    torch.testing.assert_close(z[1], h[1, 0][:, None].expand(4, 3))  # one real node: its embedding


def test_gradients_reach_w0_and_gru():
    enc = encoder_for(("both", "stc_dgnn", "attention")).train()
    out = enc(make_obs())
    out.pow(2).mean().backward()
    for layer in enc.graph.weights:
        for name in ("w0", "query", "weight_ih", "weight_hh", "bias_ih", "bias_hh"):
            grad = getattr(layer, name).grad
            assert grad is not None and grad.abs().sum() > 0, name
    for name, p in enc.named_parameters():
        assert p.grad is not None, name


# ---------------------------------------------------------------- adjacency


def test_normalized_adjacency_by_hand():
    # path graph 0 - 1 - 2 with weights 0.5 and 0.25, node 3 is padding with garbage edges;
    # the diagonal of A is ignored (self loops get weight 1).
    adj = torch.tensor(
        [
            [0.7, 0.5, 0.0, 0.9],
            [0.5, 0.0, 0.25, 0.9],
            [0.0, 0.25, 0.0, 0.9],
            [0.9, 0.9, 0.9, 0.9],
        ]
    )
    mask = torch.tensor([True, True, True, False])
    # degrees of A + I: 1.5, 1.75, 1.25
    expected = torch.tensor(
        [
            [1 / 1.5, 0.5 / (1.5 * 1.75) ** 0.5, 0.0, 0.0],
            [0.5 / (1.5 * 1.75) ** 0.5, 1 / 1.75, 0.25 / (1.75 * 1.25) ** 0.5, 0.0],
            [0.0, 0.25 / (1.75 * 1.25) ** 0.5, 1 / 1.25, 0.0],
            [0.0, 0.0, 0.0, 0.0],
        ]
    )
    got = normalized_adjacency(adj[None, None], mask[None, None])[0, 0]
    torch.testing.assert_close(got, expected)
    assert abs(expected[0, 1].item() - 0.3086067) < 1e-6  # 0.5 / sqrt(2.625)


# ---------------------------------------------------------------- config


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (
            {"modalities": "video"},
            "encoder.modalities: unknown value 'video' (choose from 'both', 'image', 'graph', 'kinematic')",
        ),
        (
            {"graph_encoder": "gat"},
            "encoder.graph_encoder: unknown value 'gat' (choose from 'stc_dgnn', 'gcn', 'gcn_gru')",
        ),
        ({"fusion": "sum"}, "encoder.fusion: unknown value 'sum' (choose from 'attention', 'concat')"),
        ({"image_dim": 0}, "encoder.image_dim: must be a positive integer"),
        ({"graph_hidden": True}, "encoder.graph_hidden: must be a positive integer"),
        ({"lstm_hidden": 2.5}, "encoder.lstm_hidden: must be a positive integer"),
        ({"cnn_channels": []}, "encoder.cnn_channels: must be a non-empty list"),
        ({"cnn_channels": "16,64"}, "encoder.cnn_channels: must be a list"),
        ({"image_dim": 130}, "encoder.attention_heads: 4 does not divide encoder.image_dim 130"),
        ({"feature_norm": "yes"}, "encoder.feature_norm: must be true or false"),
    ],
)
def test_bad_config_values_raise_user_input_error(kwargs, message):
    with pytest.raises(UserInputError) as err:
        EncoderConfig(**kwargs)
    assert str(err.value).startswith(message)
    with pytest.raises(UserInputError):
        EncoderConfig.from_dict(kwargs)


def test_config_from_dict_and_yaml_round_trip():
    with pytest.raises(UserInputError, match=r"^encoder\.hidden: unknown key"):
        EncoderConfig.from_dict({"hidden": 3})
    cfg = EncoderConfig.from_dict({"fusion": "concat", "cnn_channels": [8, 16, 32, 64]})
    assert cfg.cnn_channels == (8, 16, 32, 64)
    text = yaml.safe_dump(cfg.to_dict())
    assert EncoderConfig.from_dict(yaml.safe_load(text)) == cfg
    assert EncoderConfig.from_dict(None) == EncoderConfig()


# ---------------------------------------------------------------- heads


def test_gaussian_policy_head():
    torch.manual_seed(0)
    head = GaussianPolicyHead(32, 2, min_std=0.05)
    feats = torch.randn(5, 32) * 100  # large inputs saturate the tanh / softplus
    mean, std = head(feats)
    assert mean.shape == std.shape == (5, 2)
    assert (mean.abs() <= 1).all()
    assert (std >= 0.05).all() and torch.isfinite(std).all()
    (mean.sum() + std.sum()).backward()
    assert all(p.grad is not None for p in head.parameters())


def test_q_and_v_heads():
    torch.manual_seed(0)
    q, v = QHead(32, 2), VHead(32)
    feats, act = torch.randn(5, 32), torch.rand(5, 2) * 2 - 1
    assert q(feats, act).shape == (5,)
    assert v(feats).shape == (5,)
    assert not torch.allclose(q(feats, act), q(feats, -act))  # the action is used
    linears = [m for m in q.net if isinstance(m, torch.nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(34, 256), (256, 256), (256, 1)]


def test_mlp_layout():
    net = mlp(4, 3, hidden=(8, 6), activation=torch.nn.Tanh)
    kinds = [type(m).__name__ for m in net]
    assert kinds == ["Linear", "Tanh", "Linear", "Tanh", "Linear"]
    assert net(torch.zeros(2, 4)).shape == (2, 3)
    assert [type(m).__name__ for m in mlp(4, 3, hidden=())] == ["Linear"]


def test_state_dict_round_trip_and_deepcopy():
    enc = encoder_for(("both", "stc_dgnn", "attention"), seed=0)
    other = encoder_for(("both", "stc_dgnn", "attention"), seed=1)
    obs = make_obs()
    with torch.no_grad():
        ref = enc(obs)
        assert not torch.allclose(other(obs), ref)
        other.load_state_dict(enc.state_dict())
        torch.testing.assert_close(other(obs), ref)
        torch.testing.assert_close(copy.deepcopy(enc)(obs), ref)
