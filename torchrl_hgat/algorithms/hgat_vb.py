"""HGAT-VB (paper Sec. 5.2): a recurrent HGAT Q-network per agent group, DQN targets (eq. 12–13), a hard
target copy every few updates, epsilon-greedy exploration (eq. 11)."""
from __future__ import annotations

from dataclasses import dataclass

from tensordict.nn import TensorDictSequential
from torchrl.objectives import HardUpdate

from ..config import option
from ..modules import HGATQNet, egreedy_policy
from ..objectives import RecurrentDQNLoss
from .base import Algorithm
from .registry import register


@dataclass
class HGATVBConfig:
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    name: str = option("hgat_vb", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    double_dqn: bool = option(False, "pick the next action with the online network")
    loss_function: str = option("l2", "TD loss", choices=("l2", "l1", "smooth_l1"))
    target_update_interval: int = option(5, "copy the online network to the target every this many updates")
    eps_init: float = option(0.9, "exploration epsilon at the start (authors' code: 0.9)")
    eps_end: float = option(0.3, "exploration epsilon after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


@register
class HGATVB(Algorithm):
    """Per group: :class:`HGATQNet` -> ``QValueModule`` -> ``EGreedyModule``; :class:`RecurrentDQNLoss`;
    ``HardUpdate`` every ``target_update_interval`` updates."""

    config_class = HGATVBConfig
    scratch_keys = ("action_value", "chosen_action_value")
    bf16 = True
    egocentric = True
    models = ("auto", "hgat")  # the same network
    models_note = "its Q-network is the HGAT; Q-learning on an MLP is algo=dqn or iql"

    def make_network(self, env, group):
        return HGATQNet.from_env(env, group=group, **self.model_kwargs())

    def policy(self, nets, eps):
        return TensorDictSequential(*[egreedy_policy(net, eps_init=eps) for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        return RecurrentDQNLoss(net, group, gamma=a.gamma, double_dqn=a.double_dqn, loss_function=a.loss_function)

    def make_target_updater(self, loss):
        return HardUpdate(loss, value_network_update_interval=self.config.target_update_interval)
