"""HGAT networks (paper Sec. 5) as TensorDict modules, their exploration policies and recurrent-state helpers.

Typical use (one network per agent group; ``torchrl_hgat.modules.plotting.plot_attention`` draws attention)::

    qnet = HGATQNet.from_env(env, group="uav", hidden=256, dtype="bf16")
    env = TransformedEnv(env, make_recurrent_transform(env, qnet))  # InitTracker + zero hidden-state primer
    policy = egreedy_policy(qnet, eps_init=0.3)                      # qnet -> QValueModule -> EGreedyModule
    actor = HGATActor.from_env(env, group="uav", hidden_key="actor_hidden")
    actor_policy = eps_categorical_policy(actor, eps_init=0.3)       # ProbabilisticActor -> EGreedyModule
"""
from .exploration import egreedy_policy, eps_categorical_policy, random_actions, set_epsilon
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
    "random_actions",
    "set_epsilon",
]
