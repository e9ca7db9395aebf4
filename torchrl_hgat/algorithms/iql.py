"""IQL: independent Q-learning with a parameter-shared ``MultiAgentMLP`` Q-network per agent group on the flat
observation (:func:`~torchrl_hgat.algorithms._marl.flat_obs`), the package's one DQN loss
(:class:`~torchrl_hgat.objectives.RecurrentDQNLoss`: TD(0) on per-agent rewards, an agent's return ending where
it dies, as TorchRL's ``DQNLoss`` computes it in the sota ``multiagent/iql.py``), a hard target copy and the
epsilon-greedy protocol of HGAT-VB and DQN."""
from __future__ import annotations

from dataclasses import dataclass

from ..config import option
from ._marl import flat_obs_transforms
from ._q import QLearning
from .q_networks import FlatQNet
from .registry import register


@dataclass
class IQLConfig:
    """IQL: shared MLP Q-network on each agent's own observation, TD(0) DQN loss, epsilon-greedy.

    TorchRL's sota multiagent iql recipe, with the target and epsilon protocol of HGAT-VB/DQN; the schedule
    (recipe: lr 5e-5, 45 epochs of 4,096-transition minibatches per 60,000 frames) comes from training.*."""

    name: str = option("iql", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor (the paper's, as every method here; sota recipe: 0.9)")
    double_dqn: bool = option(False, "pick the next action with the online network")
    loss_function: str = option("l2", "TD loss", choices=("l2", "l1", "smooth_l1"))
    target_update_interval: int = option(5, "copy the online network to the target every this many updates (as "
                                            "algo=dqn; the sota recipe soft-updates with tau 0.005)", min=1)
    target_tau: float = option(0.0, "soft target update instead of the copy: target += tau (online - target) after "
                                    "every update (0: the hard copy every target_update_interval)", min=0, max=1)
    depth: int = option(2, "hidden layers of the Q-network MLP (width: model.hidden); model=dgn: its relation "
                           "convolutions", min=1)
    dueling: bool = option(False, "a dueling Q-head, Q = V + A - mean A, for model=hgat|dgn")
    activation: str = option("tanh", "hidden-layer activation of the Q-network MLP (the sota recipe's: tanh; "
                                     "algo=dqn's: relu)", choices=("tanh", "relu"))
    eps_init: float = option(0.9, "exploration epsilon at the start (as HGAT-VB; sota recipe: 0.3)")
    eps_end: float = option(0.3, "exploration epsilon after annealing (paper: 0.3; sota recipe: 0)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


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
