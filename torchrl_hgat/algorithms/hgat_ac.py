"""HGAT-AC (paper Sec. 5.3): a recurrent HGAT actor and critic per agent group (eq. 14–17), soft target
updates, epsilon-categorical exploration."""
from __future__ import annotations

from dataclasses import dataclass

from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.objectives import SoftUpdate

from ..config import option
from ..modules import HGATActor, HGATCritic, eps_categorical_policy
from ..objectives import HGATActorCriticLoss
from .base import Algorithm
from .registry import register


@dataclass
class HGATACConfig:
    """HGAT-AC: actor and critic per agent group (eq. 14–17), soft target updates, epsilon-categorical."""

    name: str = option("hgat_ac", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    loss_function: str = option("l2", "critic TD loss", choices=("l2", "l1", "smooth_l1"))
    tau: float = option(0.01, "soft target update rate of the target actor and critic (paper: 0.01)")
    entropy_coef: float = option(0.3, "weight of the entropy bonus in the actor loss (0: the paper's eq. 16 alone); "
                                      "in units of the critic's action spread when normalize_advantage")
    normalize_advantage: bool = option(True, "divide the actor term by the critic's mean spread of Q over actions")
    eps_init: float = option(0.9, "probability of a uniform action instead of a sample of pi at the start")
    eps_end: float = option(0.3, "that probability after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


class ActorCritic(nn.Module):
    """The actor and the critic of one agent group, checkpointed as one module (``actor.*``, ``critic.*``)."""

    def __init__(self, actor: HGATActor, critic: HGATCritic) -> None:
        super().__init__()
        self.actor, self.critic = actor, critic
        self.group = actor.group


@register
class HGATAC(Algorithm):
    """Per group: :class:`ActorCritic` (an :class:`HGATActor` and an :class:`HGATCritic`, each with its own GRU
    state); ``ProbabilisticActor`` + ``EGreedyModule``; :class:`HGATActorCriticLoss`; ``SoftUpdate(tau)``.
    The critic runs during collection too, so that its GRU state is stored with the transition."""

    config_class = HGATACConfig
    scratch_keys = ("logits", "action_value")
    bf16 = True
    egocentric = True
    models = ("auto", "hgat")  # the same networks
    models_note = "its actor and critic are the HGAT; PPO on an MLP or the HGAT is algo=mappo or ippo"
    critic_models = ("auto", "hgat")
    critic_models_note = "its critic is the recurrent HGAT Q-critic over the actions (eq. 15)"

    def make_network(self, env, group):
        kwargs = self.model_kwargs()
        return ActorCritic(HGATActor.from_env(env, group=group, hidden_key="actor_hidden", **kwargs),
                           HGATCritic.from_env(env, group=group, hidden_key="critic_hidden", **kwargs))

    def env_modules(self, net):
        return [net.actor, net.critic]

    def policy(self, nets, eps):
        return TensorDictSequential(*[eps_categorical_policy(net.actor, eps_init=eps) for net in nets.values()])

    def collection_policy(self, nets, eps):
        return TensorDictSequential(*[TensorDictSequential(eps_categorical_policy(net.actor, eps_init=eps), net.critic)
                                      for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        return HGATActorCriticLoss(net.actor, net.critic, group, gamma=a.gamma, loss_function=a.loss_function,
                                   entropy_coef=a.entropy_coef, normalize_advantage=a.normalize_advantage)

    def make_target_updater(self, loss):
        return SoftUpdate(loss, tau=self.config.tau)

    def check(self):
        super().check()
        if not 0.0 < self.config.tau <= 1.0:
            raise ValueError(f"algo.tau must lie in (0, 1], got {self.config.tau}")
        if self.config.entropy_coef < 0:
            raise ValueError(f"algo.entropy_coef must be >= 0, got {self.config.entropy_coef}")
