"""MADDPG (Lowe et al. 2017), the paper's baseline (Sec. 6.1): one actor per agent (parameters not shared)
on its padded observation vector, a centralised critic per agent over every agent's observation and
action of its group, discrete actions through straight-through Gumbel-softmax (:class:`MADDPGLoss`), soft
target updates; exploration with the epsilon-categorical protocol of HGAT-AC.

Assumed where the paper is silent: the critic sees the actions of the agent's own group only (predator–prey:
predators do not read the prey's actions); the agents' critics share parameters (BenchMARL's default: a
centralised critic per agent over N padded vectors would hold N x N x D weights, 83M at N = 40); two hidden
layers of ``model.hidden`` units (ReLU) in actor and critic. Both input sizes grow with N: train it at each N."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import MultiAgentMLP
from torchrl.objectives import SoftUpdate

from ..config import option
from ..modules import eps_categorical_policy
from ..objectives import MADDPGLoss
from ..transforms import PaddedObservation, padded_size
from .base import Algorithm
from .hgat_ac import ActorCritic
from .registry import register


@dataclass
class MADDPGConfig:
    """MADDPG baseline: per-agent actors and centralised critics on padded vectors, Gumbel-softmax actions."""

    name: str = option("maddpg", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    loss_function: str = option("l2", "critic TD loss", choices=("l2", "l1", "smooth_l1"))
    tau: float = option(0.01, "soft target update rate of the target actors and critics")
    tau_gumbel: float = option(1.0, "Gumbel-softmax temperature", gt=0)
    logit_reg: float = option(1e-3, "weight of the mean squared logits in the actor loss (MADDPG code)", min=0)
    depth: int = option(2, "hidden layers of the actor and critic MLPs (width: model.hidden)", min=1)
    eps_init: float = option(0.9, "probability of a uniform action instead of a sample of pi at the start")
    eps_end: float = option(0.3, "that probability after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


class ConcatMLP(nn.Module):
    """``mlp(cat(inputs, -1))``: a ``MultiAgentMLP`` over several per-agent inputs ``[*, n_a, d_k]``."""

    def __init__(self, mlp: MultiAgentMLP) -> None:
        super().__init__()
        self.mlp = mlp

    def forward(self, *inputs: torch.Tensor) -> torch.Tensor:
        return self.mlp(torch.cat(inputs, -1))


def padded_actor_critic(env, group: str, hidden: int, depth: int, share_actor: bool) -> ActorCritic:
    """An actor ``(g, "padded_obs") -> (g, "logits")`` (decentralised; one per agent unless ``share_actor``) and
    a critic ``(g, "padded_obs"), (g, "action_onehot") -> (g, "state_action_value")`` (centralised, shared),
    both ``MultiAgentMLP``s."""
    n_agents = env.full_observation_spec[(group, "state")].shape[-2]
    n_actions = env.full_action_spec[(group, "action")].space.n
    size = padded_size(env, group)
    mlp = dict(n_agents=n_agents, depth=depth, num_cells=hidden, activation_class=nn.ReLU)
    actor = TensorDictModule(MultiAgentMLP(size, n_actions, centralized=False, share_params=share_actor, **mlp),
                             in_keys=[(group, "padded_obs")], out_keys=[(group, "logits")])
    critic = TensorDictModule(ConcatMLP(MultiAgentMLP(size + n_actions, 1, centralized=True, share_params=True, **mlp)),
                              in_keys=[(group, "padded_obs"), (group, "action_onehot")],
                              out_keys=[(group, "state_action_value")])
    actor.group = critic.group = group
    actor.out_name, actor.n_actions = "logits", n_actions
    return ActorCritic(actor, critic)


@register
class MADDPG(Algorithm):
    """Per group: :func:`padded_actor_critic` (actors not shared); ``ProbabilisticActor`` + ``EGreedyModule``;
    :class:`MADDPGLoss`; ``SoftUpdate(tau)``. The env gets :class:`PaddedObservation`."""

    config_class = MADDPGConfig
    models = ("auto", "mlp")  # the same networks
    models_note = "maddpg's centralised critic reads every agent's padded vector and action, of fixed size"
    critic_models = ("auto", "mlp")
    critic_models_note = "its critic is the centralised MLP on every agent's padded vector and action"
    scratch_keys = ("logits",)

    def make_network(self, env, group):
        return padded_actor_critic(env, group, self.cfg.model.hidden, self.config.depth, share_actor=False)

    def env_transforms(self, env, groups):
        return [PaddedObservation.from_env(env, groups, self.cfg.model.normalize_states)]

    def env_modules(self, net):
        return [net.actor]

    def policy(self, nets, eps):
        return TensorDictSequential(*[eps_categorical_policy(net.actor, eps_init=eps) for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        return MADDPGLoss(net.actor, net.critic, group, gamma=a.gamma, loss_function=a.loss_function,
                          tau_gumbel=a.tau_gumbel, logit_reg=a.logit_reg)

    def make_target_updater(self, loss):
        return SoftUpdate(loss, tau=self.config.tau)
