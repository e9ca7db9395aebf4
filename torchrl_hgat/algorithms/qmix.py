"""QMIX (Rashid et al. 2018): a parameter-shared ``MultiAgentMLP`` Q-network per agent group on the flat
observation, its agents' chosen Q-values mixed by TorchRL's ``QMixer`` (monotonic, hyper-networks on a global
state) into the group's Q_tot, trained by TorchRL's ``QMixerLoss`` on the group's team reward (as TorchRL's sota
``multiagent/qmix_vdn.py``), a hard target copy and the epsilon-greedy protocol of HGAT-VB and DQN.

Choices: the global state is the env's root ``"state"`` where it has one, else the concatenation of the
group's agents' flat observations ``(a, obs)`` ``[*, n_a, D]`` (the sota recipe's); the team reward is the mean
over the group's agents of ``(a, "reward")`` (``algo.team_reward=mean``, the sota recipe's; ``sum`` adds them
up); the episode ends at the root ``done``/``terminated``, which are already team-level ``[*, 1]``. In
predator–prey each side mixes its own agents; a dead prey's Q-value is mixed as the others' (its action is
ignored by the env). The mixer's size grows with N: a checkpoint runs only at the size it was trained at."""
from __future__ import annotations

from dataclasses import dataclass

from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import QMixer
from torchrl.objectives import HardUpdate, QMixerLoss, ValueEstimators

from ..config import option
from ..modules import egreedy_policy
from ._marl import flat_obs, flat_obs_transforms, group_sizes
from .base import Algorithm
from .iql import IQLConfig
from .q_networks import FlatQNet, greedy_q
from .registry import register


@dataclass
class QMIXConfig(IQLConfig):
    """QMIX: shared MLP Q-network, QMixer on a global state, QMixerLoss on the team reward, epsilon-greedy.

    TorchRL's sota multiagent qmix_vdn recipe, with IQL's target and epsilon protocol; the schedule comes
    from training.*."""

    name: str = option("qmix", "algorithm name (set with algo=NAME)")
    mixing_embed_dim: int = option(32, "width of the mixing network", min=1)
    team_reward: str = option("mean", "the group's team reward from its agents' rewards", choices=("mean", "sum"))


def team_key(group: str, name: str) -> tuple[str, str, str]:
    """``("team", group, name)``: a root-level ``[*, 1]`` entry of the group (its Q_tot, team reward)."""
    return ("team", group, name)


class QMixNet(nn.Module):
    """The group's :class:`FlatQNet` ``qnet`` and ``mixer``: ``(a, "chosen_action_value")`` ``[*, n_a, 1]`` and
    the global state ``[*, *state_shape]`` -> ``("team", a, "chosen_action_value")`` ``[*, 1]``."""

    def __init__(self, env, group: str, hidden: int, depth: int, mixing_embed_dim: int,
                 activation: str = "tanh") -> None:
        super().__init__()
        self.qnet, self.group = FlatQNet(env, group, hidden, depth, activation), group
        spec, (obs, size), n_agents = env.full_observation_spec, flat_obs(env, group), group_sizes(env, group)[0]
        state, shape = ("state", spec["state"].shape[len(env.batch_size):]) if "state" in spec.keys() \
            else ((group, obs), (n_agents, size))
        mixer = QMixer(state_shape=shape, mixing_embed_dim=mixing_embed_dim, n_agents=n_agents, device=env.device)
        self.mixer = TensorDictModule(mixer, in_keys=[(group, "chosen_action_value"), state],
                                      out_keys=[team_key(group, "chosen_action_value")])


class TeamQMixerLoss(QMixerLoss):
    """TorchRL's ``QMixerLoss`` for group ``group``, trained on its team reward ``("next", "team", group,
    "reward")`` ``[*, 1]``: the ``team_reward`` (mean or sum) over the agents of ``("next", group, "reward")``,
    computed here, on the minibatch (so ``training.reward_scale`` applies); its ``loss`` is named ``loss_qvalue``."""

    out_keys = ["loss_qvalue"]

    def __init__(self, local_value_network, mixer_network, group: str, team_reward: str = "mean", **kwargs) -> None:
        super().__init__(local_value_network, mixer_network, **kwargs)
        if team_reward not in ("mean", "sum"):
            raise ValueError(f"team_reward must be 'mean' or 'sum', got {team_reward!r}")
        self.group, self.team_reward = group, team_reward

    def forward(self, tensordict):
        td = tensordict.clone(False)
        reward = td.get(("next", self.group, "reward"))  # [*, n_a, 1]
        team = reward.mean(-2) if self.team_reward == "mean" else reward.sum(-2)
        td.set(("next", *team_key(self.group, "reward")), team)
        return TensorDict(loss_qvalue=super().forward(td)["loss"])


@register
class QMIX(Algorithm):
    """Per group: :class:`QMixNet`; acting: its ``qnet`` -> ``QValueModule`` -> ``EGreedyModule``;
    :class:`TeamQMixerLoss` (TD(0), target Q-network and mixer); ``HardUpdate``."""

    config_class = QMIXConfig
    models = ("auto", "mlp")  # the same network
    models_note = "qmix's mixer reads fixed-size agent inputs"
    critic_models_note = "it has no critic (its mixer is part of model=)"
    scratch_keys = ("action_value", "chosen_action_value")

    def check(self):
        super().check()
        if self.config.dueling:
            raise ValueError("algo.dueling=true: qmix's agent network is the MLP, which has no dueling head")

    def make_network(self, env, group):
        a = self.config
        return QMixNet(env, group, self.cfg.model.hidden, a.depth, a.mixing_embed_dim, a.activation)

    def env_transforms(self, env, groups):
        return flat_obs_transforms(env, groups, self.cfg.model.normalize_states)

    def env_modules(self, net):
        return [net.qnet]

    def policy(self, nets, eps):
        return TensorDictSequential(*[egreedy_policy(net.qnet, eps_init=eps) for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        loss = TeamQMixerLoss(greedy_q(net.qnet), net.mixer, group, a.team_reward, action_space="categorical",
                              delay_value=True, loss_function=a.loss_function)
        loss.set_keys(action_value=(group, "action_value"), local_value=(group, "chosen_action_value"),
                      global_value=team_key(group, "chosen_action_value"), action=(group, "action"),
                      reward=team_key(group, "reward"), priority=team_key(group, "td_error"))
        loss.make_value_estimator(ValueEstimators.TD0, gamma=a.gamma)
        return loss

    def make_target_updater(self, loss):
        return HardUpdate(loss, value_network_update_interval=self.config.target_update_interval)
