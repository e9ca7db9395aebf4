"""DQN, the paper's simplest baseline (Sec. 6.1): a parameter-shared MLP Q-network per agent group on the
padded observation vector (:class:`~torchrl_hgat.transforms.PaddedObservation`), DQN targets, a hard
target copy, epsilon-greedy exploration with the same protocol as HGAT-VB.

The vector has one slot per entity of the world, so the network is built for the numbers of agents and
entities it was trained at and cannot act at others (train it at each N, as the paper does)."""
from __future__ import annotations

from dataclasses import dataclass

from ..config import option
from ..transforms import PaddedObservation
from ._q import QLearning, QLearningConfig
from .q_networks import FlatQNet
from .registry import register


@dataclass
class DQNConfig(QLearningConfig):
    """DQN baseline: shared MLP Q-network on each agent's zero-padded observation vector (paper Sec. 6.1);
    the same DQN and epsilon fields as HGAT-VB."""

    name: str = option("dqn", "algorithm name (set with algo=NAME)")
    depth: int = option(2, "hidden layers of the MLP (width: model.hidden)", min=1)


@register
class DQN(QLearning):
    """Epsilon-greedy, :class:`RecurrentDQNLoss` (one-step TD targets, nothing recurrent here) and ``HardUpdate``
    (:class:`~torchrl_hgat.algorithms._q.QLearning`, as HGAT-VB), on a ReLU :class:`FlatQNet` of the padded vector
    per group; the env gets :class:`PaddedObservation`."""

    config_class = DQNConfig
    bf16 = False  # of model=auto: TorchRL's MultiAgentMLP, no compute dtype
    egocentric = False  # the padded vector of absolute states
    own_model = "mlp"

    def own_network(self, env, group):
        return FlatQNet(env, group, self.cfg.model.hidden, self.config.depth, "relu", padded=True)

    def own_transforms(self, env, groups):
        return [PaddedObservation.from_env(env, groups, self.cfg.model.normalize_states)]
