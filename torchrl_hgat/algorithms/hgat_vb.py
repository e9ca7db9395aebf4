"""HGAT-VB (paper Sec. 5.2): a recurrent HGAT Q-network per agent group, DQN targets (eq. 12–13), a hard
target copy every few updates, epsilon-greedy exploration (eq. 11)."""
from __future__ import annotations

from dataclasses import dataclass

from ..config import option
from ..modules import HGATQNet
from ._q import QLearning, QLearningConfig
from .registry import register


@dataclass
class HGATVBConfig(QLearningConfig):
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    name: str = option("hgat_vb", "algorithm name (set with algo=NAME)")


@register
class HGATVB(QLearning):
    """Per group: :class:`HGATQNet` -> ``QValueModule`` -> ``EGreedyModule``; :class:`RecurrentDQNLoss`;
    ``HardUpdate`` every ``target_update_interval`` updates."""

    config_class = HGATVBConfig
    bf16 = True
    egocentric = True
    models = ("auto", "hgat")  # the same network
    models_note = "its Q-network is the HGAT; Q-learning on an MLP is algo=dqn or iql"

    def make_network(self, env, group):
        return HGATQNet.from_env(env, group=group, **self.model_kwargs())
