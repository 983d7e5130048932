"""Neural networks: BEV CNN, graph encoders (STC-DGNN, GCN, GCN+GRU), fusion, heads.

    enc = build_encoder(EncoderConfig(), node_feature_dim=8, n_nodes=10)
    feats = enc(obs)  # obs: dict of batched tensors; only the keys in enc.obs_keys are read
    mean, std = GaussianPolicyHead(enc.out_dim, 2)(feats)

Design choices (the paper leaves them open):
- STC-DGNN (paper eqs. 3-4, EvolveGCN-H style): per layer, W_t = GRU(Z_t, W_{t-1}) with the
  rows of W as the GRU batch, W_0 trained; Z_t = H_t^T softmax_masked(H_t Q) is a learned-
  query attention pooling of the current node embeddings (node-order invariant, ignores
  padding). Weights are per sample; the last snapshot's node embeddings are the output.
- "gcn": static 2-layer GCN on the last snapshot only; "gcn_gru": static GCN on each snapshot,
  then a GRU over time per node slot.
- Padded nodes are zeroed, get no self loop and no edges: they never influence real nodes.
- With feature_norm (default) the image feature and the node embeddings are LayerNorm-ed
  before fusion so the two modalities start at the same scale.
- Fusion "attention": nn.MultiheadAttention, query = image feature, keys/values = node
  embeddings of the last snapshot (padding masked); output concat(image, attended), 2*image_dim.
  "concat": concat(image, ego embedding, masked mean of node embeddings).
"""

from dgmrl_sumo.models.cnn import BevCNN
from dgmrl_sumo.models.config import FUSIONS, GRAPH_ENCODERS, MODALITIES, EncoderConfig
from dgmrl_sumo.models.encoder import KinematicLSTM, SceneEncoder, build_encoder
from dgmrl_sumo.models.fusion import ConcatFusion, CrossAttentionFusion
from dgmrl_sumo.models.graph import (
    GCNGRU,
    STCDGNN,
    EvolvingWeight,
    StaticGCN,
    graph_readout,
    masked_mean,
    normalized_adjacency,
)
from dgmrl_sumo.models.heads import GaussianPolicyHead, QHead, VHead, mlp

__all__ = [
    "BevCNN",
    "ConcatFusion",
    "CrossAttentionFusion",
    "EncoderConfig",
    "EvolvingWeight",
    "FUSIONS",
    "GCNGRU",
    "GRAPH_ENCODERS",
    "GaussianPolicyHead",
    "KinematicLSTM",
    "MODALITIES",
    "QHead",
    "STCDGNN",
    "SceneEncoder",
    "StaticGCN",
    "VHead",
    "build_encoder",
    "graph_readout",
    "masked_mean",
    "normalized_adjacency",
    "mlp",
]
