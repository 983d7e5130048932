"""The scene encoder: observation dict -> state feature, for every method of the paper."""

from __future__ import annotations

import torch
from torch import nn

from dgmrl_sumo.envs.spec import BEV_CHANNELS_PER_FRAME, BEV_FRAMES
from dgmrl_sumo.models.cnn import BevCNN
from dgmrl_sumo.models.config import EncoderConfig
from dgmrl_sumo.models.fusion import ConcatFusion, CrossAttentionFusion
from dgmrl_sumo.models.graph import graph_readout, make_graph_encoder


class KinematicLSTM(nn.Module):
    """The paper's SAC baseline: LSTM over the T steps of the flattened node features.

    Step input: concat over node slots of (features * mask, mask), (n_nodes * (F + 1)).
    Observations with fewer than n_nodes slots are zero padded (same as empty slots), so extra
    padding never changes the output; node order matters by design.
    """

    def __init__(self, node_feature_dim: int, n_nodes: int, hidden: int) -> None:
        super().__init__()
        self.n_nodes = n_nodes
        self.lstm = nn.LSTM(n_nodes * (node_feature_dim + 1), hidden, batch_first=True)
        self.out_dim = hidden

    def forward(self, x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        b, t_len, n, _ = x.shape
        if n > self.n_nodes:
            raise ValueError(f"observation has {n} node slots, encoder was built for {self.n_nodes}")
        m = mask > 0.5
        step = torch.cat([torch.where(m[..., None], x.float(), 0.0), m[..., None].float()], dim=-1)
        if n < self.n_nodes:
            step = nn.functional.pad(step, (0, 0, 0, self.n_nodes - n))
        out, _ = self.lstm(step.reshape(b, t_len, -1))
        return out[:, -1]


class SceneEncoder(nn.Module):
    """Maps an observation dict (batched tensors) to a feature vector (B, out_dim).

    Attributes: out_dim; obs_keys, the observation keys forward reads; cnn, graph, fusion,
    kinematic, whichever the modalities use (others are None); image_norm, node_norm
    (LayerNorm or Identity, see EncoderConfig.feature_norm).
    out_dim by modalities: image -> image_dim; graph -> 2 * graph_hidden (ego + masked mean);
    kinematic -> lstm_hidden; both + attention -> 2 * image_dim; both + concat ->
    image_dim + 2 * graph_hidden.
    """

    def __init__(self, cfg: EncoderConfig, node_feature_dim: int, n_nodes: int) -> None:
        super().__init__()
        self.cfg = cfg
        self.cnn = self.graph = self.fusion = self.kinematic = None
        mod = cfg.modalities
        if mod in ("both", "image"):
            self.cnn = BevCNN(BEV_CHANNELS_PER_FRAME * BEV_FRAMES, cfg.cnn_channels, cfg.image_dim)
        if mod in ("both", "graph"):
            self.graph = make_graph_encoder(cfg.graph_encoder, node_feature_dim, cfg.graph_hidden, cfg.graph_layers)
        if mod == "both":
            if cfg.fusion == "attention":
                self.fusion = CrossAttentionFusion(cfg.image_dim, cfg.graph_hidden, cfg.attention_heads)
            else:
                self.fusion = ConcatFusion(cfg.image_dim, cfg.graph_hidden)
        norm = cfg.feature_norm
        self.image_norm = nn.LayerNorm(cfg.image_dim) if norm and self.cnn is not None else nn.Identity()
        self.node_norm = nn.LayerNorm(cfg.graph_hidden) if norm and self.graph is not None else nn.Identity()
        if mod == "kinematic":
            self.kinematic = KinematicLSTM(node_feature_dim, n_nodes, cfg.lstm_hidden)

        self.obs_keys: tuple[str, ...] = cfg.obs_keys
        self.out_dim: int = (
            self.fusion.out_dim
            if mod == "both"
            else {"image": cfg.image_dim, "graph": 2 * cfg.graph_hidden, "kinematic": cfg.lstm_hidden}[mod]
        )

    def forward(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        mod = self.cfg.modalities
        if mod == "kinematic":
            return self.kinematic(obs["node_features"], obs["node_mask"])
        image = self.image_norm(self.cnn(obs["bev"])) if self.cnn is not None else None
        if mod == "image":
            return image
        last_mask = obs["node_mask"][:, -1] > 0.5
        nodes = self.graph(obs["node_features"], obs["adjacency"], obs["node_mask"])
        nodes = self.node_norm(nodes) * last_mask[..., None].to(nodes.dtype)
        if mod == "graph":
            return graph_readout(nodes, last_mask)
        return self.fusion(image, nodes, last_mask)


def build_encoder(cfg: EncoderConfig, node_feature_dim: int, n_nodes: int) -> SceneEncoder:
    """The scene encoder cfg describes, for node features of size node_feature_dim and
    n_nodes node slots (only the kinematic encoder depends on n_nodes)."""
    return SceneEncoder(cfg, node_feature_dim, n_nodes)
