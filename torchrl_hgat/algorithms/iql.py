"""IQL: independent Q-learning with a parameter-shared ``MultiAgentMLP`` Q-network per agent group on the flat
observation (:func:`~torchrl_hgat.algorithms._marl.flat_obs`), the package's one DQN loss
(:class:`~torchrl_hgat.objectives.RecurrentDQNLoss`: TD(0) on per-agent rewards, an agent's return ending where
it dies, as TorchRL's ``DQNLoss`` computes it in the sota ``multiagent/iql.py``), a hard target copy and the
epsilon-greedy protocol of HGAT-VB and DQN."""
from __future__ import annotations

from dataclasses import dataclass

from ..config import option
from ._marl import flat_obs_transforms
from ._q import QLearning, QLearningConfig
from .q_networks import FlatQNet
from .registry import register


@dataclass
class IQLConfig(QLearningConfig):
    """IQL: shared MLP Q-network on each agent's own observation, TD(0) DQN loss, epsilon-greedy.

    TorchRL's sota multiagent iql recipe, with the target and epsilon protocol of HGAT-VB/DQN; the schedule
    (recipe: lr 5e-5, 45 epochs of 4,096-transition minibatches per 60,000 frames) comes from training.*. The
    fields are :class:`~torchrl_hgat.algorithms._q.QLearningConfig`'s, those below with the sota recipe's values
    beside them, and ``activation``."""

    name: str = option("iql", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor (the paper's, as every method here; sota recipe: 0.9)")
    target_update_interval: int = option(5, "copy the online network to the target every this many updates (as "
                                            "algo=dqn; the sota recipe soft-updates with tau 0.005)", min=1)
    depth: int = option(2, "hidden layers of the Q-network MLP (width: model.hidden); model=dgn: its relation "
                           "convolutions", min=1)
    activation: str = option("tanh", "hidden-layer activation of the Q-network MLP (the sota recipe's: tanh; "
                                     "algo=dqn's: relu)", choices=("tanh", "relu"))
    eps_init: float = option(0.9, "exploration epsilon at the start (as HGAT-VB; sota recipe: 0.3)")
    eps_end: float = option(0.3, "exploration epsilon after annealing (paper: 0.3; sota recipe: 0)")


@register
class IQL(QLearning):
    """Per group: :class:`FlatQNet` -> ``QValueModule`` -> ``EGreedyModule``; :class:`RecurrentDQNLoss` (TD(0),
    target network; the network has no memory, so nothing recurrent) on ``(a, "reward")``; ``HardUpdate``."""

    config_class = IQLConfig
    own_model = "mlp"

    def own_network(self, env, group):
        return FlatQNet(env, group, self.cfg.model.hidden, self.config.depth, self.config.activation)

    def own_transforms(self, env, groups):
        return flat_obs_transforms(env, groups, self.cfg.model.normalize_states)
