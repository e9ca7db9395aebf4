"""HGAT-VB (paper Sec. 5.2): a recurrent HGAT Q-network per agent group, DQN targets (eq. 12–13), a hard
target copy every few updates, epsilon-greedy exploration (eq. 11).

Its defaults are its recipe (docs/results.md): the paper's replay ratio (128 updates per 3,200-frame batch, 4 per 100
timeslots), lr 3e-3 and a target copy every 200 updates."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..config import option
from ._q import QLearning, QLearningConfig
from .registry import register


@dataclass
class HGATVBConfig(QLearningConfig):
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    #: the recipe's training settings (:func:`~torchrl_hgat.config.training_defaults`)
    training_defaults: ClassVar[dict] = {"lr": 3e-3, "updates_per_batch": 128}
    name: str = option("hgat_vb", "algorithm name (set with algo=NAME)")
    target_update_interval: int = option(200, "copy the online network to the target every this many updates "
                                              "(paper: 5)")


@register
class HGATVB(QLearning):
    """Per group: :class:`~torchrl_hgat.modules.HGATQNet` (``model=auto|hgat``) -> ``QValueModule`` -> ``EGreedyModule``; :class:`RecurrentDQNLoss`;
    ``HardUpdate`` every ``target_update_interval`` updates."""

    config_class = HGATVBConfig
    bf16 = True  # of model=auto
    egocentric = True
    own_model = "hgat"
