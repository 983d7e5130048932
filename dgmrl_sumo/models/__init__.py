"""Neural networks: BEV CNN, graph encoders (STC-DGNN, GCN, GCN+GRU), fusion, heads."""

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
