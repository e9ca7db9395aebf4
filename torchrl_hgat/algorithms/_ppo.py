"""What MAPPO and IPPO share: the config, a parameter-shared ``MultiAgentMLP`` actor (categorical over the
actions) and critic per agent group, TorchRL's ``MAPPOLoss``/``IPPOLoss`` and ``MultiAgentGAE``.

On-policy: the loop stores the batch just collected and empties it after the batch's updates. The
advantages need the batch in time order, so :meth:`PPO.process_batch` computes GAE on the collector batch
``[worlds, time]`` (with the critic of that moment, as TorchRL's sota ``mappo_ippo.py``) before the loop
flattens it into the buffer; the losses then read the stored ``(a, "advantage")`` and ``(a, "value_target")``.
``training.updates_per_batch`` minibatches of ``training.batch_size`` transitions are drawn without
replacement: ``epochs = updates_per_batch * batch_size / frames_per_batch``.

``model=hgat`` (:func:`hgat_actor`, :func:`hgat_critic`) replaces the MLPs with HGAT networks that read the entity
states and masks, at any N (``critic_model=`` sets the critic's network alone): the actor is an :class:`~torchrl_hgat.modules.HGATActor` (its GRU state carried by the env, stored
with each transition: the loss recomputes each transition's log-probability from it, one step); the critic is
:class:`HGATFeatures` (``gru=False``) then :class:`ValueHead`, centralised for MAPPO by the mean over the world's
agents of the critic's last hidden layer (docs/training.md, "Algorithm × model").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict.nn import InteractionType, TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.modules import ProbabilisticActor
from torchrl.objectives import ValueEstimators
from torchrl.objectives.value import MultiAgentGAE

from ..config import option
from ..modules import HGATActor, HGATCritic, eps_categorical_policy
from ._marl import agent_done, agent_mlp, flat_obs, flat_obs_transforms, group_sizes
from .base import Algorithm
from .hgat_ac import ActorCritic


@dataclass
class PPOConfig:
    """The PPO fields of ``mappo`` and ``ippo``; defaults from TorchRL's sota ``multiagent/mappo_ippo.yaml``
    except where a help text says otherwise.

    The schedule is the loop's, shared by every method here: the recipe's ``lr`` 5e-5, 45 epochs of 4,096-frame
    minibatches over 60,000-frame batches and gradient-norm clip 40 map to ``training.lr``,
    ``training.updates_per_batch``, ``training.batch_size``, ``training.frames_per_batch`` and
    ``training.grad_clip`` (set them there: e.g. ``training.updates_per_batch=250 training.batch_size=512``
    with the default 3,200-frame batches is that recipe's 40 epochs)."""

    gamma: float = option(0.95, "discount factor (the paper's, as every method here; sota recipe: 0.9)")
    lmbda: float = option(0.9, "GAE lambda")
    clip_epsilon: float = option(0.2, "PPO ratio clip", gt=0)
    entropy_coef: float = option(0.01, "entropy bonus weight (MAPPOLoss's default, Yu et al. 2022; the sota recipe's "
                                       "0 is for continuous actions)", min=0)
    critic_coef: float = option(1.0, "critic loss weight", min=0)
    loss_critic_type: str = option("smooth_l1", "critic loss", choices=("l2", "l1", "smooth_l1"))
    normalize_advantage: bool = option(True, "standardise advantages per agent over each minibatch (MAPPOLoss's "
                                             "default; the sota recipe: False): rewards here differ in scale by "
                                             "env and N")
    depth: int = option(2, "hidden layers of the actor and critic MLPs (width: model.hidden)", min=1)
    activation: str = option("tanh", "hidden-layer activation of the actor and critic MLPs (the sota recipe's)",
                             choices=("tanh", "relu"))


class ScalarDiagnostics:
    """Mixin for a PPO loss: its per-agent diagnostics (``ESS`` ``[n_a]``, ``explained_variance`` ``[n_a, 1]``)
    averaged over the agents, so that every output is a scalar."""

    def forward(self, tensordict):
        return super().forward(tensordict).apply(lambda v: v.mean() if v.ndim else v)


def categorical_sampler(actor: TensorDictModule) -> ProbabilisticActor:
    """``a ~ Categorical((g, "logits"))`` into ``(g, "action")`` ``[*, n_a]`` with its log-probability
    ``(g, "action_log_prob")`` (what the PPO ratio needs), for the actor of group ``actor.group``."""
    g = actor.group
    return ProbabilisticActor(actor, in_keys={"logits": (g, "logits")}, out_keys=[(g, "action")],
                              distribution_class=torch.distributions.Categorical, return_log_prob=True,
                              default_interaction_type=InteractionType.RANDOM)


class HGATFeatures(HGATCritic):
    """:class:`~torchrl_hgat.modules.HGATCritic` without its output layer: writes its last hidden layer (the GRU
    state, or with ``gru=False`` the ReLU of the FC layer) ``(a, "critic_features")`` ``[*, n_a, H]``."""

    out_name = "critic_features"

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.core.recurrent.head = nn.Identity()


class ValueHead(nn.Module):
    """``features [*, n_a, H] -> [*, n_a, 1]``: a ``Linear`` of each agent's features; ``centralised``: of the
    agent's features concatenated to their mean over the world's ``n_a`` agents ``[*, 1, H]``."""

    def __init__(self, hidden: int, centralised: bool) -> None:
        super().__init__()
        self.centralised = centralised
        self.linear = nn.Linear(hidden * (2 if centralised else 1), 1)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        if self.centralised:
            features = torch.cat([features, features.mean(-2, keepdim=True).expand_as(features)], -1)
        return self.linear(features)


#: the keys a GAE reads and writes, named as in the loss
GAE_KEYS = ("advantage", "value", "value_target", "reward", "done", "terminated")


def state_and_next_values(critic, params, batch, value_key):
    """The critic's values ``value_key`` of a batch ``[worlds, time]`` ``(V(s_t), V(s_t+1))``, each
    ``[worlds, time, n_a, 1]``, with one critic call per state: the next state of step ``t`` is the state of
    ``t + 1`` wherever every critic input is the same in both (the world was not reset after ``t``), and the critic
    runs on the other next states only (the batch's last step, and a step before a reset). Equal, up to float
    noise, to GAE's two calls, on the transitions and on their next states."""
    keys, time, steps = critic.in_keys, batch.ndim - 1, batch.shape[-1]
    states, following = batch.select(*keys), batch.get("next").select(*keys)
    fresh = torch.zeros(batch.shape, dtype=torch.bool, device=batch.device)
    fresh[..., -1] = True
    for key in keys:
        now, nxt = states.get(key).narrow(time, 1, steps - 1), following.get(key).narrow(time, 0, steps - 1)
        fresh[..., :-1] |= (now != nxt).reshape(*now.shape[:batch.ndim], -1).any(-1)
    with params.to_module(critic):
        value = critic(states).get(value_key)
        next_value = torch.empty_like(value)
        next_value.narrow(time, 0, steps - 1).copy_(value.narrow(time, 1, steps - 1))
        next_value[fresh] = critic(following[fresh]).get(value_key)
    return value, next_value


def hgat_actor(env, group: str, model: dict) -> HGATActor:
    """``model=hgat``: an :class:`~torchrl_hgat.modules.HGATActor` ``-> (g, "logits")`` ``[*, n_a, n_actions]``
    (hidden key ``"actor_hidden"``); ``model``: the HGAT keyword arguments (``cfg.model.kwargs()``)."""
    return HGATActor.from_env(env, group=group, hidden_key="actor_hidden", **model)


def hgat_critic(env, group: str, centralised: bool, model: dict) -> TensorDictSequential:
    """``critic_model=hgat``: :class:`HGATFeatures` (``gru=False``: GAE runs it on each stored transition and its next
    state with no carried state) ``->`` :class:`ValueHead` ``-> (g, "state_value")`` ``[*, n_a, 1]``."""
    features = HGATFeatures.from_env(env, group=group, **{**model, "gru": False})
    head = TensorDictModule(ValueHead(model["hidden"], centralised), in_keys=[(group, "critic_features")],
                            out_keys=[(group, "state_value")])
    critic = TensorDictSequential(features, head)
    critic.group = group
    return critic


class PPO(Algorithm):
    """Per group: :class:`ActorCritic` of an actor ``-> (g, "logits")`` ``[*, n_a, n_actions]`` and a critic
    ``-> (g, "state_value")`` ``[*, n_a, 1]`` (centralised when ``centralised_critic``), each a ``MultiAgentMLP`` on the
    flat observation (:func:`~torchrl_hgat.algorithms._marl.flat_obs`; ``model=auto|mlp``, ``critic_model=mlp``) or
    an HGAT network on the entity states (``model=hgat``, ``critic_model=hgat``: :func:`hgat_actor`,
    :func:`hgat_critic`); ``critic_model=auto`` is the critic of ``model=``. ``loss_class`` with ``MultiAgentGAE``;
    no target network. Collection samples pi; evaluation is epsilon-categorical (as HGAT-AC)."""

    on_policy = True
    explores_by_epsilon = False
    scratch_keys = ("logits",)
    models = ("auto", "mlp", "hgat")  # auto and mlp: the same MLPs
    critic_models = ("auto", "mlp", "hgat")
    centralised_critic: ClassVar[bool]
    loss_class: ClassVar[type]

    def __init__(self, cfg) -> None:
        super().__init__(cfg)
        self.hgat = cfg.model.name == "hgat"  # the actor
        self.hgat_critic = self.hgat if cfg.model.critic == "auto" else cfg.model.critic == "hgat"
        self.losses = {}  # group -> its loss, whose critic process_batch runs
        self.estimators = {}  # group -> GAE on the values of state_and_next_values (HGAT critics)

    @property
    def egocentric(self) -> bool:
        """``model.frame=egocentric`` runs where an HGAT network reads it (the actor or the critic); an MLP beside
        it reads the padded vector of absolute states, as always."""
        return self.hgat or self.hgat_critic

    def make_network(self, env, group):
        model = self.model_kwargs()
        n_agents, n_actions = group_sizes(env, group)

        def mlp(n_out: int, centralized: bool, out_name: str) -> TensorDictModule:
            """A ``MultiAgentMLP`` on the flat observation ``-> (group, out_name)`` ``[*, n_a, n_out]``."""
            obs, size = flat_obs(env, group)
            net = TensorDictModule(agent_mlp(size, n_out, n_agents, centralized, self.cfg.model.hidden,
                                             self.config.depth, self.config.activation),
                                   in_keys=[(group, obs)], out_keys=[(group, out_name)])
            net.group = group
            return net

        if self.hgat:
            actor = hgat_actor(env, group, model)
        else:
            actor = mlp(n_actions, False, "logits")
            actor.out_name, actor.n_actions = "logits", n_actions
        critic = (hgat_critic(env, group, self.centralised_critic, model) if self.hgat_critic
                  else mlp(1, self.centralised_critic, "state_value"))
        return ActorCritic(actor, critic)

    def env_transforms(self, env, groups):
        """The padded vector where an MLP reads it; none where both networks are HGAT (they read the entity states
        and masks)."""
        if self.hgat and self.hgat_critic:
            return []
        return flat_obs_transforms(env, groups, self.cfg.model.normalize_states)

    def env_modules(self, net):
        return [net.actor]

    def policy(self, nets, eps):
        return TensorDictSequential(*[eps_categorical_policy(net.actor, eps_init=eps) for net in nets.values()])

    def collection_policy(self, nets, eps):
        return TensorDictSequential(*[categorical_sampler(net.actor) for net in nets.values()])

    def make_loss(self, group, net):
        a = self.config
        loss = self.loss_class(categorical_sampler(net.actor), net.critic, clip_epsilon=a.clip_epsilon,
                               entropy_coeff=a.entropy_coef, critic_coeff=a.critic_coef,
                               loss_critic_type=a.loss_critic_type, normalize_advantage=a.normalize_advantage)
        loss.set_keys(action=(group, "action"), sample_log_prob=(group, "action_log_prob"),
                      value=(group, "state_value"), advantage=(group, "advantage"),
                      value_target=(group, "value_target"), reward=(group, "reward"), done=(group, "done"),
                      terminated=(group, "terminated"))
        # the HGAT drops the entities nobody observes (data-dependent shapes, which torch.vmap cannot batch): its
        # values come from :func:`state_and_next_values`, and GAE reads them
        loss.make_value_estimator(ValueEstimators.MAGAE, gamma=a.gamma, lmbda=a.lmbda,
                                  deactivate_vmap=self.hgat_critic)
        if self.hgat_critic:
            self.estimators[group] = MultiAgentGAE(gamma=a.gamma, lmbda=a.lmbda, value_network=None)
            self.estimators[group].set_keys(**{k: getattr(loss.tensor_keys, k) for k in GAE_KEYS})
        loss.loss_mask_key = (group, "alive")  # dead prey take no part in the loss; no mask where absent
        self.losses[group] = loss
        return loss

    def make_target_updater(self, loss):
        return None

    def process_batch(self, batch, groups):
        """A collector batch ``[worlds, time]`` -> the same with per-agent done flags (:func:`agent_done`) and
        each group's GAE ``(g, "advantage")``, ``(g, "value_target")`` ``[worlds, time, n_a, 1]`` from its
        critic now, on rewards times ``training.reward_scale``."""
        missing = [g for g in groups if g not in self.losses]
        if missing:
            raise RuntimeError(f"process_batch needs the losses of groups {missing}: call make_loss first")
        batch = agent_done(batch, groups)
        scale = self.cfg.training.reward_scale
        for g in groups:
            loss, td = self.losses[g], batch.clone(False)
            if scale != 1.0:
                td.set(("next", g, "reward"), td.get(("next", g, "reward")) * scale)
            with torch.no_grad():
                if g in self.estimators:
                    value, next_value = state_and_next_values(loss.critic_network, loss.critic_network_params, td,
                                                              loss.tensor_keys.value)
                    td.set(loss.tensor_keys.value, value)
                    td.set(("next", loss.tensor_keys.value), next_value)
                    self.estimators[g](td)
                else:
                    loss.value_estimator(td, params=loss.critic_network_params,
                                         target_params=loss.target_critic_network_params)
            for key in ("advantage", "value_target"):
                batch.set((g, key), td.get((g, key)))
        return batch

    def epsilon_at(self, frames):
        """0: collection samples pi itself (the PPO ratio needs its log-probabilities)."""
        return 0.0

    def check(self):
        for key in ("gamma", "lmbda"):
            if not 0.0 <= getattr(self.config, key) <= 1.0:
                raise ValueError(f"algo.{key} must lie in [0, 1], got {getattr(self.config, key)}")
