"""What the Q-learning algorithms (``hgat_vb``, ``dqn``, ``dgn``, ``iql``) share, whatever their network: the DQN
fields of their configs, epsilon-greedy acting, the one DQN loss (:class:`~torchrl_hgat.objectives.RecurrentDQNLoss`),
a hard target copy and the choice of Q-network (``model=auto`` the algorithm's own, or any of
:data:`~.q_networks.Q_MODELS`, :func:`~.q_networks.make_q_network`)."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from tensordict.nn import TensorDictSequential
from torchrl.objectives import HardUpdate, SoftUpdate

from ..config import option
from ..modules import egreedy_policy
from ..objectives import RecurrentDQNLoss
from .base import Algorithm
from .q_networks import DUELING_MODELS, Q_MODELS, make_q_network, q_network_transforms


@dataclass
class QLearningConfig:
    """DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11); ``name`` set by each algorithm."""

    name: str = option("", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    double_dqn: bool = option(False, "pick the next action with the online network")
    loss_function: str = option("l2", "TD loss", choices=("l2", "l1", "smooth_l1"))
    target_update_interval: int = option(5, "copy the online network to the target every this many updates")
    target_tau: float = option(0.0, "soft target update instead of the copy: target += tau (online - target) after "
                                    "every update (0: the hard copy every target_update_interval)", min=0, max=1)
    eps_init: float = option(0.9, "exploration epsilon at the start (authors' code: 0.9)")
    eps_end: float = option(0.3, "exploration epsilon after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")
    depth: int = option(2, "hidden layers of model=mlp, relation convolutions of model=dgn (the HGAT's "
                           "communication layers are model.n_hops)", min=1)
    dueling: bool = option(False, "a dueling Q-head, Q = V + A - mean A (Wang et al. 2016), for the HGAT and DGN "
                                  "Q-networks")


class QLearning(Algorithm):
    """Per group: the Q-network (writing ``(a, "action_value")``) -> ``QValueModule`` -> ``EGreedyModule``;
    :class:`RecurrentDQNLoss`; ``HardUpdate`` every ``algo.target_update_interval`` updates, or ``SoftUpdate`` with
    ``algo.target_tau > 0``.

    ``model=auto`` (or the name in :attr:`own_model`) is the algorithm's own network (:meth:`own_network`,
    :meth:`own_transforms`); another of :data:`~.q_networks.Q_MODELS` is built by
    :func:`~.q_networks.make_q_network` with ``algo.depth``. bf16 and the egocentric frame exist for the HGAT."""

    scratch_keys = ("action_value", "chosen_action_value")
    models = ("auto", *Q_MODELS)
    #: the ``model=NAME`` that ``auto`` is
    own_model: ClassVar[str]

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.network = self.own_model if cfg.model.name == "auto" else cfg.model.name
        self.bf16 = self.egocentric = self.network == "hgat"

    def own_network(self, env, group):
        """The algorithm's own Q-network of ``group`` (``model=auto``); here the generic one of :attr:`own_model`."""
        return make_q_network(self.own_model, env, group, self.model_kwargs(), self.config.depth,
                              dueling=self.config.dueling)

    def own_transforms(self, env, groups):
        """What :meth:`own_network` reads beyond the env's entries."""
        return q_network_transforms(self.own_model, env, groups, self.cfg.model.normalize_states)

    def make_network(self, env, group):
        if self.network == self.own_model:
            return self.own_network(env, group)
        return make_q_network(self.network, env, group, self.model_kwargs(), self.config.depth,
                              getattr(self.config, "activation", "relu"), self.config.dueling)

    def env_transforms(self, env, groups):
        if self.network == self.own_model:
            return self.own_transforms(env, groups)
        return q_network_transforms(self.network, env, groups, self.cfg.model.normalize_states)

    def check(self):
        super().check()
        if self.config.dueling and self.network not in DUELING_MODELS:
            raise ValueError(f"algo.dueling=true: the dueling head exists for model={'|'.join(DUELING_MODELS)}; "
                             f"algo={self.config.name} model={self.cfg.model.name} trains the "
                             f"{self.network} Q-network")

    def policy(self, nets, eps):
        return TensorDictSequential(*[egreedy_policy(net, eps_init=eps) for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        return RecurrentDQNLoss(net, group, gamma=a.gamma, double_dqn=a.double_dqn, loss_function=a.loss_function)

    def make_target_updater(self, loss):
        if self.config.target_tau > 0:
            return SoftUpdate(loss, tau=self.config.target_tau)
        return HardUpdate(loss, value_network_update_interval=self.config.target_update_interval)
