"""HGAT-VB (paper Sec. 5.2): a recurrent HGAT Q-network per agent group, DQN targets (eq. 12–13), a hard
target copy every few updates, epsilon-greedy exploration (eq. 11)."""
from __future__ import annotations

from dataclasses import dataclass

from ..config import option
from ._q import QLearning, QLearningConfig
from .registry import register


@dataclass
class HGATVBConfig(QLearningConfig):
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    name: str = option("hgat_vb", "algorithm name (set with algo=NAME)")


@register
class HGATVB(QLearning):
    """Per group: :class:`~torchrl_hgat.modules.HGATQNet` (``model=auto|hgat``) -> ``QValueModule`` -> ``EGreedyModule``; :class:`RecurrentDQNLoss`;
    ``HardUpdate`` every ``target_update_interval`` updates."""

    config_class = HGATVBConfig
    bf16 = True  # of model=auto
    egocentric = True
    own_model = "hgat"
