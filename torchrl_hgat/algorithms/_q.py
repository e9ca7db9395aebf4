"""What the Q-learning algorithms (``hgat_vb``, ``dqn``, ``dgn``, ``iql``) share, whatever their network: the DQN
fields of their configs, epsilon-greedy acting, the one DQN loss (:class:`~torchrl_hgat.objectives.RecurrentDQNLoss`)
and a hard target copy. An algorithm adds its network (``make_network``) and what else its network reads."""
from __future__ import annotations

from dataclasses import dataclass

from tensordict.nn import TensorDictSequential
from torchrl.objectives import HardUpdate

from ..config import option
from ..modules import egreedy_policy
from ..objectives import RecurrentDQNLoss
from .base import Algorithm


@dataclass
class QLearningConfig:
    """DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11); ``name`` set by each algorithm."""

    name: str = option("", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    double_dqn: bool = option(False, "pick the next action with the online network")
    loss_function: str = option("l2", "TD loss", choices=("l2", "l1", "smooth_l1"))
    target_update_interval: int = option(5, "copy the online network to the target every this many updates")
    eps_init: float = option(0.9, "exploration epsilon at the start (authors' code: 0.9)")
    eps_end: float = option(0.3, "exploration epsilon after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


class QLearning(Algorithm):
    """Per group: the network (writing ``(a, "action_value")``) -> ``QValueModule`` -> ``EGreedyModule``;
    :class:`RecurrentDQNLoss`; ``HardUpdate`` every ``algo.target_update_interval`` updates."""

    scratch_keys = ("action_value", "chosen_action_value")

    def policy(self, nets, eps):
        return TensorDictSequential(*[egreedy_policy(net, eps_init=eps) for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        return RecurrentDQNLoss(net, group, gamma=a.gamma, double_dqn=a.double_dqn, loss_function=a.loss_function)

    def make_target_updater(self, loss):
        return HardUpdate(loss, value_network_update_interval=self.config.target_update_interval)
