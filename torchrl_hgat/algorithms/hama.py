"""HAMA (Ryu et al., AAAI 2020), the paper's closest baseline (Sec. 6.1): hierarchical graph attention over
entity groups in the actor and in the critic, no inter-agent communication, MADDPG-style training with
Gumbel-softmax actions (:class:`MADDPGLoss`), parameters shared within a group.

There is no public code; assumed from the paper: the actor is the HGAT actor without communication and
without the GRU (``HGATActor(comm=False, gru=False)``: it reads the agent's own observation graph); the
critic is centralised: agent i attends to every agent of its group (state and one-hot action) and every
entity of the other groups (state), with the same HGAT layer (:class:`HAMACritic`); the critic does not read
other groups' actions. Both are size-free, so a HAMA policy runs at any number of agents."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from ..config import option
from ..modules import HGATActor, HGATCore
from .hgat_ac import ActorCritic
from .maddpg import MADDPG, MADDPGConfig
from .registry import register


@dataclass
class HAMAConfig(MADDPGConfig):
    """HAMA baseline: HGAT actor without communication, centralised HGAT critic, Gumbel-softmax MADDPG training."""

    name: str = option("hama", "algorithm name (set with algo=NAME)")


class HAMACritic(TensorDictModuleBase):
    """Q_i(x, a) of agent group ``group``: reads ``(g, "state")`` of every entity group and
    ``(group, "action_onehot")`` ``[*, n_a, n_actions]``, writes ``(group, "state_action_value")`` ``[*, n_a, 1]``.

    An :class:`HGATCore` (no communication, no GRU) whose observation masks are all True: the agents' own
    group embeds ``[state, one-hot action]``, the other groups their states.
    """

    def __init__(self, group: str, state_dims: dict, n_actions: int, hidden: int, heads: int, attn_impl: str = "auto",
                 state_scale: dict | None = None) -> None:
        super().__init__()
        self.group, self.groups = group, list(state_dims)
        dims = {g: d + (n_actions if g == group else 0) for g, d in state_dims.items()}
        self.core = HGATCore(group, dims, self.groups, n_out=1, hidden=hidden, heads=heads, comm=False, gru=False,
                             attn_impl=attn_impl)
        self.in_keys = [(g, "state") for g in self.groups] + [(group, "action_onehot")]
        self.out_keys = [(group, "state_action_value")]
        self.scaled_groups = [g for g in (state_scale or {}) if g in self.groups]
        for g in self.scaled_groups:  # not persistent: derived from the env, so checkpoints stay env-free
            loc, scale = state_scale[g]
            self.register_buffer(f"state_loc_{g}", torch.as_tensor(loc, dtype=torch.float32), persistent=False)
            self.register_buffer(f"state_scale_{g}", torch.as_tensor(scale, dtype=torch.float32), persistent=False)

    def forward(self, tensordict):
        states = {}
        for g in self.groups:
            s = tensordict.get((g, "state"))
            if g in self.scaled_groups:
                s = (s - getattr(self, f"state_loc_{g}")) / getattr(self, f"state_scale_{g}")
            states[g] = s
        own = states[self.group]
        states[self.group] = torch.cat([own, tensordict.get((self.group, "action_onehot")).to(own.dtype)], -1)
        batch, n_a = own.shape[:-2], own.shape[-2]
        masks = {g: torch.ones(*batch, n_a, states[g].shape[-2], dtype=torch.bool, device=own.device) for g in self.groups}
        flat = {g: s.reshape(-1, *s.shape[-2:]) for g, s in states.items()}
        out, _ = self.core(flat, {g: m.reshape(-1, *m.shape[-2:]) for g, m in masks.items()}, None)
        if tensordict.get(self.group, None) is None:
            tensordict.set(self.group, TensorDict(batch_size=(*batch, n_a), device=tensordict.device))
        tensordict.set(self.out_keys[0], out.reshape(*batch, n_a, 1).float())
        return tensordict


@register
class HAMA(MADDPG):
    """MADDPG's loss, policy and target updates on size-free HGAT actors and critics (no padded vector)."""

    config_class = HAMAConfig
    models = ("auto",)
    models_note = "its networks are HAMA's own: the HGAT actor without communication, the HAMA critic"
    critic_models_note = "its critic is HAMA's own"

    def make_network(self, env, group):
        m = self.model_kwargs()  # fp32: the critic has no bf16 path
        actor = HGATActor.from_env(env, group=group, **{**m, "comm": False, "gru": False})
        spec = env.full_observation_spec
        groups = list(dict.fromkeys([group, *spec[(group, "obs_mask")].keys()]))
        scale = env.state_scale() if m["normalize_states"] else None
        critic = HAMACritic(group, {g: spec[(g, "state")].shape[-1] for g in groups},
                            env.full_action_spec[(group, "action")].space.n, m["hidden"], m["heads"], m["attn_impl"],
                            scale)
        return ActorCritic(actor, critic)

    def env_transforms(self, env, groups):
        return []  # no padded vector: the HGAT networks read the entity states and masks
