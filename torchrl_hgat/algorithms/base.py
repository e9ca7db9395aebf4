"""The algorithm plug-in interface: what the trainer, the evaluation and the tournament ask of an algorithm.

An :class:`Algorithm` is built from a whole :class:`~torchrl_hgat.config.Config` and, for every agent group,
builds the group's network (the module a checkpoint stores under ``networks[group]``), the exploring policy
used for collection, the acting policy used for evaluation, the loss, its target updater and the optimiser's
parameters. It says whether it trains from a replay buffer (off-policy) or from the batch just collected
(``on_policy``); the loop honours that and never asks for the algorithm's name or type.

Its config is a dataclass (one per algorithm, in the algorithm's file) with a ``name`` field; the algorithm
and its config are registered together with :func:`register`. See docs/training.md, "Add an algorithm".
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.data import LazyTensorStorage, SamplerWithoutReplacement, TensorDictReplayBuffer
from torchrl.objectives import LossModule
from torchrl.objectives.utils import TargetNetUpdater

from ..config import ConfigError
from ..environment import make_env
from ..heuristics import fixed_groups
from ..objectives import AgentMultiStep


class Algorithm(ABC):
    """Base class of the algorithms; subclasses set ``config_class`` and implement the four abstract builders.

    Args:
        cfg: the whole run's config (``cfg.algo`` is an instance of ``config_class``).

    Builders every algorithm implements, per agent group ``group``:

    - :meth:`make_network` ``(env, group) -> nn.Module``: everything that learns for the group (what a
      checkpoint stores); it depends on the env's specs only, never on the number of agents;
    - :meth:`policy` ``(nets, eps) -> TensorDictSequential``: the acting policy of the groups in ``nets``, writing
      ``(group, "action")``, with its exploration epsilon set to ``eps`` (0: greedy);
    - :meth:`make_loss` ``(group, net) -> LossModule`` with ``loss_*`` outputs;
    - :meth:`make_target_updater` ``(loss) -> TargetNetUpdater | None``.

    Groups of ``training.fixed_groups`` get no network (:meth:`build_networks`) and so no loss, learner or
    checkpoint entry; the loop and the evaluation run :meth:`with_fixed` of the policies, which appends theirs.

    Defaults that subclasses may override: :meth:`collection_policy` (the policy run while collecting:
    :meth:`policy`), :meth:`env_modules` (the TensorDict modules inside a network that run in the env, whose
    recurrent state the env must carry), :meth:`env_transforms` (what else the networks read), :meth:`train_parameters`, :meth:`process_batch` (n-step returns when
    the config has ``n_steps > 1``), :meth:`replay_buffer` and :meth:`epsilon_at`.

    ``models`` names the ``model=NAME`` values the algorithm trains (``cfg.model.name``, which its builders
    read); :meth:`check_model` refuses the others with ``models_note`` as the reason; ``critic_models`` and
    ``critic_models_note`` do the same for ``critic_model=NAME`` (``cfg.model.critic``).
    """

    config_class: ClassVar[type]
    on_policy: ClassVar[bool] = False  # True: train on the batch just collected, then discard it
    explores_by_epsilon: ClassVar[bool] = True  # False: epsilon_at is unused (e.g. PPO samples its own policy)
    #: entries the policy writes for acting only, dropped before transitions are stored
    scratch_keys: ClassVar[tuple[str, ...]] = ()
    #: whether the networks run in bf16 under ``model.dtype=bf16`` (else they run in fp32 only)
    bf16: ClassVar[bool] = False
    #: whether every network reads ``model.frame=egocentric`` (else the algorithm runs in the absolute frame only)
    egocentric: ClassVar[bool] = False
    #: the ``model=NAME`` values it trains (``auto``: its own network; another name may be that same network)
    models: ClassVar[tuple[str, ...]] = ("auto",)
    #: why it trains no other model (the end of :meth:`check_model`'s refusal)
    models_note: ClassVar[str] = "it trains its own network only"
    #: the ``critic_model=NAME`` values it trains (``auto``: the critic ``model=`` gives, or no critic)
    critic_models: ClassVar[tuple[str, ...]] = ("auto",)
    #: why it trains no other critic
    critic_models_note: ClassVar[str] = "it has no critic"

    def __init__(self, cfg) -> None:
        if not isinstance(cfg.algo, self.config_class):
            raise TypeError(f"{type(self).__name__} needs cfg.algo to be a {self.config_class.__name__}, "
                            f"got {type(cfg.algo).__name__}")
        self.cfg, self.config = cfg, cfg.algo

    # ------------------------------------------------------------------------------------- to implement
    @abstractmethod
    def make_network(self, env, group: str) -> nn.Module:
        ...

    @abstractmethod
    def policy(self, nets: dict, eps: float) -> TensorDictSequential:
        ...

    @abstractmethod
    def make_loss(self, group: str, net: nn.Module) -> LossModule:
        ...

    @abstractmethod
    def make_target_updater(self, loss: LossModule) -> TargetNetUpdater | None:
        ...

    # ------------------------------------------------------------------------------------------ defaults
    def build_networks(self, env, groups=None) -> dict[str, nn.Module]:
        """``{group: make_network(env, group)}`` for ``groups`` (when None, the groups of ``env.group_map`` that
        learn: all but those of ``training.fixed_groups``)."""
        if groups is None:
            fixed = fixed_groups(self.cfg)
            groups = [g for g in env.group_map if g not in fixed]
        return {g: self.make_network(env, g).to(self.cfg.training.device) for g in groups}

    def with_fixed(self, policy: TensorDictModuleBase) -> TensorDictModuleBase:
        """``policy`` (of the learning groups) followed by the fixed policies of ``training.fixed_groups``
        (:class:`~torchrl_hgat.heuristics.FixedGroups`); ``policy`` itself when none is set."""
        fixed = fixed_groups(self.cfg).make(self.cfg.env)
        return TensorDictSequential(policy, *fixed) if fixed else policy

    def collection_policy(self, nets: dict, eps: float) -> TensorDictSequential:
        """The policy that collects training data (everything whose output the loss reads from the buffer)."""
        return self.policy(nets, eps)

    def env_modules(self, net: nn.Module) -> list[TensorDictModuleBase]:
        """The TensorDict modules of ``net`` that run in the env (their recurrent state is carried there)."""
        return [net]

    def env_transforms(self, env, groups: list[str]) -> list:
        """TorchRL transforms that compute what the networks of ``groups`` read beyond the env's own entries
        and their recurrent state (e.g. a padded observation vector); ``env`` is the base env. None here."""
        return []

    def make_env(self, nets: dict, num_envs: int | None = None, seed: int | None = None):
        """The configured env, ready for the policies of ``nets`` (:func:`~torchrl_hgat.environment.make_env`)."""
        modules = [m for net in nets.values() for m in self.env_modules(net)]
        return make_env(self.cfg.env, modules, num_envs=num_envs, seed=seed, device=self.cfg.training.device,
                        extra_transforms=[lambda base: self.env_transforms(base, list(nets))])

    def model_kwargs(self) -> dict:
        """``cfg.model``'s network keyword arguments, ``dtype`` resolved (fp32 unless the algorithm runs bf16) and
        ``frame`` (:meth:`frame`)."""
        kwargs = {**self.cfg.model.kwargs(self.cfg.training.device), "frame": self.frame()}
        return kwargs if self.bf16 else {**kwargs, "dtype": "fp32"}

    def frame(self) -> str:
        """``model.frame`` resolved: ``auto`` is egocentric where every network reads it (:attr:`egocentric`),
        absolute elsewhere."""
        frame = getattr(self.cfg.model, "frame", "absolute")
        return ("egocentric" if self.egocentric else "absolute") if frame == "auto" else frame

    def check_dtype(self) -> None:
        """Raise ``ValueError`` for ``model.dtype=bf16`` on an algorithm whose networks run in fp32 only."""
        if self.cfg.model.dtype == "bf16" and not self.bf16:
            raise ValueError(f"model.dtype=bf16: algo={self.config.name} runs in fp32 only (bf16 autocast exists "
                             f"for the HGAT networks of hgat_vb and hgat_ac); set model.dtype=fp32 or auto")

    def check_frame(self) -> None:
        """Raise ``ValueError`` for ``model.frame=egocentric`` on an algorithm whose networks read absolute states."""
        if getattr(self.cfg.model, "frame", "absolute") == "egocentric" and not self.egocentric:
            raise ValueError(f"model.frame=egocentric: algo={self.config.name} has networks that read absolute states "
                             f"(the egocentric frame exists for the HGAT networks of hgat_vb, hgat_ac and of "
                             f"model=hgat under mappo and ippo); set model.frame=absolute")

    def check_model(self) -> None:
        """Raise :class:`~torchrl_hgat.config.ConfigError` for a ``model=NAME`` not among :attr:`models` or a
        ``critic_model=NAME`` not among :attr:`critic_models`."""
        name, critic = self.cfg.model.name, self.cfg.model.critic
        if name not in self.models:
            raise ConfigError(f"model={name}: algo={self.config.name} trains model={'|'.join(self.models)} only "
                              f"({self.models_note})")
        if critic not in self.critic_models:
            raise ConfigError(f"critic_model={critic}: algo={self.config.name} trains "
                              f"critic_model={'|'.join(self.critic_models)} only ({self.critic_models_note})")

    def train_parameters(self, loss: LossModule) -> list[nn.Parameter]:
        """What the group's optimiser trains: the loss's parameters that take gradients (not the targets)."""
        return [p for p in loss.parameters() if p.requires_grad]

    def make_optimizer(self, params: list[nn.Parameter]) -> torch.optim.Optimizer:
        return torch.optim.Adam(params, lr=self.cfg.training.lr)

    def process_batch(self, batch: TensorDictBase, groups: list[str]) -> TensorDictBase:
        """A collector batch ``[worlds, time]`` of ``groups`` -> the transitions to store (n-step returns of
        :class:`~torchrl_hgat.objectives.AgentMultiStep` when the config has ``n_steps > 1``)."""
        n_steps = getattr(self.config, "n_steps", 1)
        return AgentMultiStep(n_steps, self.config.gamma, groups)(batch) if n_steps > 1 else batch

    def replay_buffer(self) -> TensorDictReplayBuffer:
        """Off-policy: ``training.buffer_size`` transitions, sampled uniformly. On-policy: one collector batch,
        sampled without replacement (the loop empties it after the batch's updates)."""
        t = self.cfg.training
        if self.on_policy:
            return TensorDictReplayBuffer(storage=LazyTensorStorage(t.frames_per_batch, device=t.device),
                                          sampler=SamplerWithoutReplacement(), batch_size=t.batch_size)
        return TensorDictReplayBuffer(storage=LazyTensorStorage(t.buffer_size, device=t.device),
                                      batch_size=t.batch_size)

    def epsilon_at(self, frames: int) -> float:
        """Exploration epsilon after ``frames`` frames: ``eps_init`` for ``eps_hold_frames``, then linear to
        ``eps_end`` over ``eps_decay_frames``."""
        a = self.config
        progress = min(max(frames - a.eps_hold_frames, 0) / max(a.eps_decay_frames, 1), 1.0)
        return a.eps_init + (a.eps_end - a.eps_init) * progress

    def check(self) -> None:
        """Raise ``ValueError`` naming a bad field of the algorithm's config."""
        a = self.config
        for key in ("eps_init", "eps_end"):
            if not 0.0 <= getattr(a, key) <= 1.0:
                raise ValueError(f"algo.{key} must lie in [0, 1], got {getattr(a, key)}")
        if getattr(a, "n_steps", 1) < 1:
            raise ValueError(f"algo.n_steps must be >= 1, got {a.n_steps}")
        if not 0.0 <= a.gamma <= 1.0:
            raise ValueError(f"algo.gamma must lie in [0, 1], got {a.gamma}")
