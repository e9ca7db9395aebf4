"""MAPPO (Yu et al. 2022): PPO with a decentralised parameter-shared actor and a centralised critic per agent
group, through TorchRL's ``MAPPOLoss`` and ``MultiAgentGAE`` (shared pieces: :mod:`._ppo`).

The critic reads every agent's flat observation of the group (``MultiAgentMLP(centralized=True)``); its input
grows with N, so a checkpoint runs only at the size it was trained at. ``model=hgat`` trains HGAT networks instead,
at any N: the critic is centralised by the mean over the world's agents of its last hidden layer
(:func:`~torchrl_hgat.algorithms._ppo.hgat_critic`); ``critic_model=`` sets the critic alone."""
from __future__ import annotations

from dataclasses import dataclass

from torchrl.objectives import MAPPOLoss

from ..config import option
from ._ppo import PPO, PPOConfig, ScalarDiagnostics
from .registry import register


@dataclass
class MAPPOConfig(PPOConfig):
    """MAPPO: shared MLP actor, centralised MLP critic over the group's observations, clipped PPO + GAE.

    TorchRL's sota mappo_ippo recipe; the schedule comes from training.* (PPOConfig)."""

    name: str = option("mappo", "algorithm name (set with algo=NAME)")


class GroupMAPPOLoss(ScalarDiagnostics, MAPPOLoss):
    """TorchRL's ``MAPPOLoss`` with scalar diagnostics."""


@register
class MAPPO(PPO):
    """:class:`~torchrl_hgat.algorithms._ppo.PPO` with a centralised critic and ``MAPPOLoss``."""

    config_class = MAPPOConfig
    centralised_critic = True
    loss_class = GroupMAPPOLoss
