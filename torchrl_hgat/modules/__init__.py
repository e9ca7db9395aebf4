"""HGAT networks (paper Sec. 5) as TensorDict modules, their exploration policies and recurrent-state helpers."""
from .exploration import EpsilonCategorical, egreedy_policy, eps_categorical_policy
from .hgat import (
    CommunicationHGAT,
    GroupEncoders,
    GRUCell,
    HGATLayer,
    ObservationHGAT,
    RecurrentUnit,
    attention_weights,
    masked_attention,
)
from .networks import HGATActor, HGATCore, HGATCritic, HGATQNet
from .recurrent import hidden_primer, make_recurrent_transform

__all__ = [
    "CommunicationHGAT",
    "EpsilonCategorical",
    "GRUCell",
    "GroupEncoders",
    "HGATActor",
    "HGATCore",
    "HGATCritic",
    "HGATLayer",
    "HGATQNet",
    "ObservationHGAT",
    "RecurrentUnit",
    "attention_weights",
    "egreedy_policy",
    "eps_categorical_policy",
    "hidden_primer",
    "make_recurrent_transform",
    "masked_attention",
]
