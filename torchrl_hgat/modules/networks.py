"""The HGAT networks of the paper (Figure 3) as TensorDict modules: Q-network, actor and critic.

Each network serves one agent group ``a`` (parameters shared by its agents, separate per group). It reads
the keys of docs/contract.md §2 for any leading batch shape ``[*]``, any number of agents ``n_a`` and
entities ``n_g``:

- ``(g, "state")`` float ``[*, n_g, d_g]`` for ``a`` and its observation groups,
- ``(a, "obs_mask", g)`` bool ``[*, n_a, n_g]``, ``(a, "comm_mask", a)`` bool ``[*, n_a, n_a]``,
- ``(a, hidden_key)`` float ``[*, n_a, H]`` (zeros when absent) and ``"is_init"`` bool ``[*, 1]``
  (worlds where it is True start from a zero state; see :mod:`torchrl_hgat.modules.recurrent`),

and writes ``(a, out_key)`` ``[*, n_a, n_actions]`` and ``("next", a, hidden_key)`` ``[*, n_a, H]``.
"""
from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import nn

from ..edges import Edges, edges_to_mask, mask_to_edges
from .frame import FRAMES, EgocentricFrame, sensing_range
from .hgat import (ATTN_IMPLS, CommunicationHGAT, FlatEdges, GroupEncoders, ObservationHGAT, RecurrentUnit,
                   observed_only, observed_senders)

DTYPES = {"fp32": None, "bf16": torch.bfloat16}
ATTENTIONS = ("auto", "dense", "sparse")


class HGATCore(nn.Module):
    """Encoders -> observation HGAT -> communication HGAT (n_hops) -> concat(e', e'') -> recurrent unit.

    Entities of the other groups that no agent of a world observes are dropped before encoding (the
    output does not depend on them), so the keys and values are computed once per observed entity.
    Ablations (paper Table A1): ``obs_hgat=False`` uses the agent's own embedding as e' (no observation
    layer, no encoders of other groups); ``comm=False`` drops the communication layers and e'';
    ``gru=False`` puts Linear + ReLU in place of the GRU (no recurrent state).

    With an :class:`~torchrl_hgat.modules.frame.EgocentricFrame` ``frame`` (``model.frame=egocentric``) the states
    are read in the agent's own frame: each entity is encoded from its frame-free features (rest of the state, border
    distances; never its position), and the observation and communication attention add each pair's relative
    state to the sender's key and value (``states`` are then the raw env states).

    ``forward(states {g: [B, n_g, d_g]}, obs_masks {g: [B, n_a, n_g]}, comm_mask [B, n_a, n_a],
    h [B, n_a, H] | None)`` -> ``(out [B, n_a, n_out], h' [B, n_a, H] | None)``; a mask may instead be the
    neighbour list :class:`~torchrl_hgat.edges.Edges` of its True entries (sparse attention).
    """

    def __init__(
        self,
        group: str,
        state_dims: Mapping[str, int],
        obs_groups: Sequence[str],
        n_out: int = 5,
        hidden: int = 256,
        heads: int = 4,
        n_hops: int = 1,
        obs_hgat: bool = True,
        comm: bool = True,
        gru: bool = True,
        attn_impl: str = "auto",
        frame: EgocentricFrame | None = None,
    ) -> None:
        super().__init__()
        self.group, self.hidden = group, hidden
        self.obs_groups = list(obs_groups) if obs_hgat else []
        encoded = [group] + [g for g in self.obs_groups if g != group]
        missing = [g for g in encoded if g not in state_dims]
        if missing:
            raise ValueError(f"state_dims lacks the groups {missing}")
        self.frame = frame
        dims = {g: state_dims[g] if frame is None else frame.feature_dim(g) for g in encoded}
        self.encoders = GroupEncoders(dims, hidden)
        rel_obs = None if frame is None else {g: frame.rel_dim(g) for g in self.obs_groups}
        rel_comm = None if frame is None else frame.rel_dim(None)
        self.obs = ObservationHGAT(group, self.obs_groups, hidden, heads, attn_impl, rel_obs) if obs_hgat else None
        self.comm = CommunicationHGAT(group, hidden, heads, n_hops, attn_impl, rel_comm) if comm else None
        self.recurrent = RecurrentUnit(hidden * (2 if comm else 1), hidden, n_out, gru)

    @property
    def entity_groups(self) -> list[str]:
        """The groups whose states the network reads."""
        return list(self.encoders.encoders)

    def forward(self, states, obs_masks, comm_mask, h=None, return_attention: bool = False):
        if return_attention:  # the attention over every entity, observed or not
            return self.forward_observed(states, obs_masks, comm_mask, h, True)
        return self.forward_observed(*self.observed(states, obs_masks), comm_mask, h)

    def observed(self, states, obs_masks, multiple: int = 1):
        """``(states, obs_masks)`` without the entities of other groups that nobody in their world observes
        (:func:`~torchrl_hgat.modules.hgat.observed_only`, their count rounded up to ``multiple``; for neighbour
        lists :func:`~torchrl_hgat.modules.hgat.observed_senders`)."""
        states, obs_masks = dict(states), dict(obs_masks)
        n_a = states[self.group].shape[-2]
        for g in self.obs_groups:
            if g == self.group:
                continue
            if isinstance(obs_masks[g], Edges):
                states[g], obs_masks[g] = observed_senders(states[g], obs_masks[g], n_a)
            else:
                states[g], obs_masks[g] = observed_only(states[g], obs_masks[g], multiple)
        return states, obs_masks

    def forward_observed(self, states, obs_masks, comm_mask, h=None, return_attention: bool = False):
        """:meth:`forward` on the states and masks as they are (no entity dropped; with dense masks its shapes are the
        inputs', so it can be compiled)."""
        rel_obs = rel_comm = None
        if self.frame is None:
            emb = self.encoders(states)
        else:
            emb = self.encoders({g: self.frame.features(g, s) for g, s in states.items() if g in self.entity_groups})
            obs_masks, rel_obs = dict(obs_masks), {}
            for g in self.obs_groups:
                obs_masks[g], rel_obs[g] = self._relative(states, obs_masks[g], g)
            if self.comm is not None:
                comm_mask, rel_comm = self._relative(states, comm_mask, None)
        attention = {}
        if self.obs is None:
            e1 = emb[self.group]
        elif return_attention:
            e1, attention["obs"] = self.obs(emb, obs_masks, True, rel_obs)
        else:
            e1 = self.obs(emb, obs_masks, rel=rel_obs)
        x = e1
        if self.comm is not None:
            if return_attention:
                e2, attention["comm"] = self.comm(e1, comm_mask, True, rel_comm)
            else:
                e2 = self.comm(e1, comm_mask, rel=rel_comm)
            x = torch.cat([e1, e2], dim=-1)
        batch, n_a = x.shape[:-2], x.shape[-2]
        if self.recurrent.gru and h is None:
            h = x.new_zeros(*batch, n_a, self.hidden)
        out, h_next = self.recurrent(x.flatten(0, -2), None if h is None else h.flatten(0, -2))
        out = out.unflatten(0, (*batch, n_a))
        h_next = None if h_next is None else h_next.unflatten(0, (*batch, n_a))
        if return_attention:
            return out, h_next, attention
        return out, h_next

    def _relative(self, states, mask, g: str | None):
        """The pairs' relative states for senders of group ``g`` (None: the agents' messages) under ``mask``.

        Dense mask ``[B, n_a, n_l]`` -> (mask, ``[B, n_a, n_l, c]``); edges -> (:class:`FlatEdges`, ``[E, c]``, one row
        per edge in its order).
        """
        own = states[self.group]
        senders = own if g is None else states[g]
        if isinstance(mask, Edges):
            mask = FlatEdges(*mask.flat(own.shape[-2], senders.shape[-2]))
        if isinstance(mask, FlatEdges):
            recv = own.reshape(-1, own.shape[-1]).index_select(0, mask.recv)
            send = senders.reshape(-1, senders.shape[-1]).index_select(0, mask.send)
            return mask, self.frame.relative(recv, send, g)
        return mask, self.frame.relative(own.unsqueeze(-2), senders.unsqueeze(-3), g)


class _HGATModule(TensorDictModuleBase):
    """TensorDict wrapper of :class:`HGATCore` for agent group ``group`` (see the module docstring)."""

    out_name = "action_value"

    def __init__(
        self,
        group: str,
        state_dims: Mapping[str, int],
        obs_groups: Sequence[str],
        n_actions: int = 5,
        hidden: int = 256,
        heads: int = 4,
        n_hops: int = 1,
        obs_hgat: bool = True,
        comm: bool = True,
        gru: bool = True,
        hidden_key: str = "hidden",
        dtype: str = "fp32",
        attn_impl: str = "auto",
        state_scale: Mapping[str, tuple] | None = None,
        attention: str = "auto",
        neighbours=None,
        frame: str = "absolute",
        sensing_range: float | None = None,
    ) -> None:
        if frame not in FRAMES:
            raise ValueError(f"frame must be one of {FRAMES}, got {frame!r}")
        if dtype not in DTYPES:
            raise ValueError(f"dtype must be one of {tuple(DTYPES)}, got {dtype!r}")
        if attn_impl not in ATTN_IMPLS:
            raise ValueError(f"attn_impl must be one of {ATTN_IMPLS}, got {attn_impl!r}")
        if attention not in ATTENTIONS:
            raise ValueError(f"attention must be one of {ATTENTIONS}, got {attention!r}")
        ego = None
        if frame == "egocentric":
            if state_scale is None:
                raise ValueError("frame='egocentric' needs state_scale (env.state_scale(); from_env gives it)")
            ego = EgocentricFrame(group, state_dims, state_scale, sensing_range)
        core = HGATCore(group, state_dims, obs_groups, n_actions, hidden, heads, n_hops, obs_hgat, comm, gru,
                        attn_impl, ego)
        mask_keys = [(group, "obs_mask", g) for g in core.obs_groups] + ([(group, "comm_mask", group)] if comm else [])
        in_keys = [(g, "state") for g in core.entity_groups]
        if neighbours is None:  # the masks come with the data
            in_keys += mask_keys
        else:  # rebuilt from the states by the env's rule
            missing = [k for k in mask_keys if k not in neighbours.mask_keys]
            if missing:
                raise ValueError(f"the neighbour rule {neighbours!r} gives no {missing}")
            in_keys += [k for k in neighbours.in_keys if k not in in_keys]
        out_keys = [(group, self.out_name)]
        if gru:
            in_keys += [(group, hidden_key), "is_init"]
            out_keys.append(("next", group, hidden_key))
        super().__init__()
        self.in_keys, self.out_keys = in_keys, out_keys
        self.core = core
        self.group, self.n_actions, self.hidden, self.hidden_key = group, n_actions, hidden, hidden_key
        self.dtype = dtype
        self.neighbours, self.mask_keys = neighbours, mask_keys
        self.sparse = attention == "sparse" or (attention == "auto" and neighbours is not None)
        self.frame = frame
        # the egocentric frame scales its own features (core.frame); the absolute one scales the states here
        self.scaled_groups = [g for g in (state_scale or {}) if g in core.entity_groups and ego is None]
        for g in self.scaled_groups:  # not persistent: derived from the env, so checkpoints stay env-free
            loc, scale = state_scale[g]
            self.register_buffer(f"state_loc_{g}", torch.as_tensor(loc, dtype=torch.float32), persistent=False)
            self.register_buffer(f"state_scale_{g}", torch.as_tensor(scale, dtype=torch.float32), persistent=False)

    @classmethod
    def from_env(cls, env, group: str, normalize_states: bool = False, **config):
        """Build for agent group ``group`` from the env's specs (group names, state sizes, n_actions).

        ``normalize_states=True`` maps each state to about [-1, 1] with ``env.state_scale()``
        (``{g: (loc, scale)}``) before the encoders. An env that emits no masks (``masks="none"``) must have
        ``neighbour_rule()``: the network then rebuilds its neighbour lists from the states with it.
        ``frame="egocentric"`` reads the world's bounds and velocity scales from ``env.state_scale()`` and the
        sensing range from ``env.obs_range`` (:class:`~torchrl_hgat.modules.frame.EgocentricFrame`);
        ``normalize_states`` then changes nothing.
        """
        if group not in env.group_map:
            raise ValueError(f"{group!r} is not an agent group of the env: {list(env.group_map)}")
        obs_spec = env.full_observation_spec
        if (group, "obs_mask") in obs_spec.keys(True):
            obs_groups = list(obs_spec[(group, "obs_mask")].keys())
            comm_groups = list(obs_spec[(group, "comm_mask")].keys())
        elif hasattr(env, "neighbour_rule"):
            config["neighbours"] = env.neighbour_rule()
            keys = config["neighbours"].mask_keys
            obs_groups = [k[2] for k in keys if k[:2] == (group, "obs_mask")]
            comm_groups = [k[2] for k in keys if k[:2] == (group, "comm_mask")]
        else:
            raise ValueError(f"the env emits no masks of group {group!r} and has no neighbour_rule()")
        if comm_groups != [group]:
            raise ValueError(f"only communication inside the group is supported, got comm groups {comm_groups}")
        state_dims = {g: obs_spec[(g, "state")].shape[-1] for g in [group, *obs_groups]}
        n_actions = env.full_action_spec[(group, "action")].space.n
        if normalize_states or config.get("frame") == "egocentric":
            config["state_scale"] = env.state_scale()
        if config.get("frame") == "egocentric":
            config.setdefault("sensing_range", sensing_range(env))
        return cls(group, state_dims, obs_groups, n_actions=n_actions, **config)

    @property
    def gru(self) -> bool:
        return self.core.recurrent.gru

    def _autocast(self):
        if DTYPES[self.dtype] is None:
            return contextlib.nullcontext()
        device = next(self.parameters()).device
        return torch.autocast(device_type=device.type, dtype=DTYPES[self.dtype])

    def _inputs(self, td: TensorDictBase):
        a = self.group
        states = {g: td.get((g, "state")) for g in self.core.entity_groups}
        for g in self.scaled_groups:
            states[g] = (states[g] - getattr(self, f"state_loc_{g}")) / getattr(self, f"state_scale_{g}")
        masks = self._masks(td)
        obs_masks = {g: masks[(a, "obs_mask", g)] for g in self.core.obs_groups}
        comm_mask = masks[(a, "comm_mask", a)] if self.core.comm is not None else None
        h = None
        if self.gru:
            h = td.get((a, self.hidden_key), None)
            is_init = td.get("is_init", None)
            if h is not None and is_init is not None:
                h = h.masked_fill(is_init.unsqueeze(-1), 0.0)
        return states, obs_masks, comm_mask, h

    def _masks(self, td: TensorDictBase) -> dict:
        """``{mask key: bool [*, n_a, n_g]}`` (dense attention) or ``{mask key: Edges}`` over the flattened batch
        (sparse), read from ``td`` or rebuilt from its states by the env's neighbour rule."""
        if self.neighbours is None:
            masks = {k: td.get(k) for k in self.mask_keys}
            if self.sparse:
                masks = {k: mask_to_edges(m.reshape(-1, *m.shape[-2:])) for k, m in masks.items()}
            return masks
        worlds = td.get((self.group, "state")).shape[:-2]  # the leading dims: one world each
        tensors = {k: td.get(k).reshape(-1, *td.get(k).shape[len(worlds):]) for k in self.neighbours.in_keys}
        edges = self.neighbours(tensors, self.mask_keys)
        if self.sparse:
            return {k: edges[k] for k in self.mask_keys}
        masks = {}
        for k in self.mask_keys:  # dense attention on rebuilt masks (small worlds)
            n_a, n_g = tensors[(k[0], "state")].shape[-2], tensors[(k[2], "state")].shape[-2]
            masks[k] = edges_to_mask(edges[k], worlds.numel(), n_a, n_g).reshape(*worlds, n_a, n_g)
        return masks

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        with self._autocast():
            out, h_next = self.core(*self._inputs(tensordict))
        state = tensordict.get((self.group, "state"))
        batch, n_a = state.shape[:-2], state.shape[-2]
        prefixes = [(self.group,)] + ([("next", self.group)] if self.gru else [])
        for prefix in prefixes:
            if tensordict.get(prefix, None) is None:
                tensordict.set(prefix, TensorDict(batch_size=(*batch, n_a), device=tensordict.device))
        tensordict.set((self.group, self.out_name), out.float())
        if self.gru:
            tensordict.set(("next", self.group, self.hidden_key), h_next.float())
        return tensordict

    def attention(self, tensordict: TensorDictBase) -> dict:
        """Attention weights: ``{"obs": {g: [*, heads, n_a, n_g]}, "comm": [[*, heads, n_a, n_a] per hop]}``."""
        with torch.no_grad(), self._autocast():
            _, _, attention = self.core(*self._inputs(tensordict), return_attention=True)
        obs = {g: w.float() for g, w in attention.get("obs", {}).items()}
        return {"obs": obs, "comm": [w.float() for w in attention.get("comm", [])]}


class HGATQNet(_HGATModule):
    """HGAT-VB Q-network of one agent group: writes ``(a, "action_value")`` ``[*, n_a, n_actions]``.

    Args: ``group``; ``state_dims {g: d_g}``; ``obs_groups`` (the keys of ``(a, "obs_mask")``);
    ``n_actions=5``; ``hidden=256``; ``heads=4``; ``n_hops=1``; ablations ``obs_hgat``, ``comm``, ``gru``;
    ``hidden_key="hidden"``; ``dtype="fp32"|"bf16"`` (CPU/GPU autocast, fp32 weights);
    ``attn_impl="auto"|"manual"|"sdpa"`` (auto: hand-written for bf16 training on CPU, SDPA otherwise);
    ``frame="absolute"|"egocentric"`` with ``state_scale`` and ``sensing_range`` (egocentric inputs,
    :mod:`torchrl_hgat.modules.frame`). ``from_env(env, group=..., **config)`` reads the first four from specs.
    """


class HGATCritic(_HGATModule):
    """HGAT-AC critic of one agent group: Q-values ``(a, "action_value")`` ``[*, n_a, n_actions]``.

    Same arguments as :class:`HGATQNet`; give it its own ``hidden_key`` (e.g. ``"critic_hidden"``)
    when it runs beside an actor.
    """


class HGATActor(_HGATModule):
    """HGAT-AC actor of one agent group: writes ``(a, "logits")`` ``[*, n_a, n_actions]`` of pi.

    Same arguments as :class:`HGATQNet`; give it its own ``hidden_key`` (e.g. ``"actor_hidden"``)
    when it runs beside a critic.
    """

    out_name = "logits"
