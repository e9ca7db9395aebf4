"""IPPO (de Witt et al. 2020): PPO with a decentralised parameter-shared actor and critic per agent group,
through TorchRL's ``IPPOLoss`` and ``MultiAgentGAE`` (shared pieces: :mod:`._ppo`).

On UAV recon and predator–prey both read the padded vector, whose length grows with N: a checkpoint runs only
at the size it was trained at. On a VMAS task whose observation does not depend on N it runs at any N, and so does
``model=hgat`` (HGAT actor and critic on the entity states: :func:`~torchrl_hgat.algorithms._ppo.hgat_actor`, :func:`~torchrl_hgat.algorithms._ppo.hgat_critic`)."""
from __future__ import annotations

from dataclasses import dataclass

from torchrl.objectives import IPPOLoss

from ..config import option
from ._ppo import PPO, PPOConfig, ScalarDiagnostics
from .registry import register


@dataclass
class IPPOConfig(PPOConfig):
    """IPPO: shared MLP actor and critic on each agent's own observation, clipped PPO + GAE.

    TorchRL's sota mappo_ippo recipe with centralised_critic=False; the schedule comes from training.*."""

    name: str = option("ippo", "algorithm name (set with algo=NAME)")


class GroupIPPOLoss(ScalarDiagnostics, IPPOLoss):
    """TorchRL's ``IPPOLoss`` with scalar diagnostics."""


@register
class IPPO(PPO):
    """:class:`~torchrl_hgat.algorithms._ppo.PPO` with a decentralised critic and ``IPPOLoss``."""

    config_class = IPPOConfig
    centralised_critic = False
    loss_class = GroupIPPOLoss
