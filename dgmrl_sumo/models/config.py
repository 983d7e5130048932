"""Encoder configuration: which modalities, which graph encoder, which fusion, and sizes."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from dgmrl_sumo.core.config_section import ConfigSection
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.envs.spec import OBS_KEYS

MODALITIES = ("both", "image", "graph", "kinematic")
GRAPH_ENCODERS = ("stc_dgnn", "gcn", "gcn_gru")
FUSIONS = ("attention", "concat")


@dataclass
class EncoderConfig(ConfigSection):
    """Scene-encoder settings (the ``encoder:`` block of an experiment yaml).

    modalities: "both" (DGMRL: BEV CNN + graph), "image" (EPRL: CNN only), "graph"
        (graph encoder + readout), "kinematic" (the paper's SAC baseline: LSTM over the
        flattened node features, no scene understanding).
    graph_encoder: "stc_dgnn" (EvolveGCN-style evolving weights, the paper's), "gcn"
        (static GCN on the last snapshot), "gcn_gru" (static GCN per snapshot, GRU per node).
    fusion: "attention" (cross attention, image queries nodes) or "concat".
    cnn_channels: output channels of the conv layers (first stride 3, the others stride 2).
    image_dim: size of the image feature (also the attention width; heads must divide it).
    graph_hidden: width of every graph layer's node embeddings.
    graph_layers: number of GCN layers.
    attention_heads: heads of the cross attention.
    lstm_hidden: hidden size of the kinematic LSTM.
    feature_norm: LayerNorm on the image feature and on each node embedding (padded nodes
        stay 0) before fusion / readout. Without it the two modalities differ in scale by
        ~100x at initialisation (image features ~0.02, STC-DGNN embeddings ~5).
    """

    SECTION = "encoder"

    modalities: str = "both"
    graph_encoder: str = "stc_dgnn"
    fusion: str = "attention"
    cnn_channels: tuple[int, ...] = (16, 64, 128, 256)
    image_dim: int = 128
    graph_hidden: int = 64
    graph_layers: int = 2
    attention_heads: int = 4
    lstm_hidden: int = 64
    feature_norm: bool = True

    def __post_init__(self) -> None:
        _choice("modalities", self.modalities, MODALITIES)
        _choice("graph_encoder", self.graph_encoder, GRAPH_ENCODERS)
        _choice("fusion", self.fusion, FUSIONS)
        if isinstance(self.cnn_channels, (str, bytes)) or not hasattr(self.cnn_channels, "__iter__"):
            raise UserInputError(
                f"encoder.cnn_channels: must be a list of positive integers, got {self.cnn_channels!r}"
            )
        self.cnn_channels = tuple(self.cnn_channels)
        if not self.cnn_channels or not all(_is_pos_int(c) for c in self.cnn_channels):
            raise UserInputError(
                f"encoder.cnn_channels: must be a non-empty list of positive integers, got {list(self.cnn_channels)!r}"
            )
        for key in ("image_dim", "graph_hidden", "graph_layers", "attention_heads", "lstm_hidden"):
            value = getattr(self, key)
            if not _is_pos_int(value):
                raise UserInputError(f"encoder.{key}: must be a positive integer, got {value!r}")
        if not isinstance(self.feature_norm, bool):
            raise UserInputError(f"encoder.feature_norm: must be true or false, got {self.feature_norm!r}")
        if self.image_dim % self.attention_heads:
            raise UserInputError(
                f"encoder.attention_heads: {self.attention_heads} does not divide encoder.image_dim {self.image_dim}"
            )


    @property
    def obs_keys(self) -> tuple[str, ...]:
        """The observation keys an encoder of these settings reads."""
        return MODALITY_KEYS[self.modalities]


GRAPH_KEYS = ("node_features", "adjacency", "node_mask")
#: the observation keys (envs.spec.OBS_KEYS) each modality reads
MODALITY_KEYS = {"both": OBS_KEYS, "image": ("bev",), "graph": GRAPH_KEYS, "kinematic": ("node_features", "node_mask")}


def _choice(key: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        options = ", ".join(repr(c) for c in choices)
        raise UserInputError(f"encoder.{key}: unknown value {value!r} (choose from {options})")


def _is_pos_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value > 0
