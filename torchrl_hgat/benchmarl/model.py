"""HGAT as a BenchMARL model: :class:`HgatConfig` (a ``ModelConfig``) and its :class:`Hgat` (a BenchMARL ``Model``).

One :class:`Hgat` serves one agent group ``a`` with parameters shared by its agents (it is size-free; BenchMARL's
``share_params=False`` is refused). It reads what :class:`~torchrl_hgat.benchmarl.TorchrlHgatClass` keeps beside
the observation, not ``(a, "observation")``:

- ``("entities", g)`` float ``[*, n_g, d_g]`` for ``a`` and the groups it observes (scaled states),
- ``(a, "obs_mask", g)`` bool ``[*, n_a, n_g]``, ``(a, "comm_mask", a)`` bool ``[*, n_a, n_a]``,
- with ``gru=True``: ``(a, "_hidden_hgat_<model_index>")`` ``[*, n_a, hidden]`` and ``"is_init"`` ``[*, 1]``,

runs :class:`~torchrl_hgat.modules.networks.HGATCore` (encoders, observation HGAT, communication HGAT; with
``frame="egocentric"`` on the states unscaled to the env's units, read relative to each agent) to the features
``x_i``, then the recurrent unit to ``z_i`` ``[*, n_a, hidden]``, and writes BenchMARL's one output key:

- decentralised (policies, Q-networks: ``logits``, ``action_value``): ``(a, key)`` ``[*, n_a, n_out]`` = head(z_i),
  the layout of :class:`~torchrl_hgat.modules.HGATQNet` / ``HGATActor``, so their checkpoints load whole;
- centralised (critics): the pooled ``m = mean_i z_i``; ``key`` ``[*, n_out]`` = head(m) when BenchMARL wants no
  agent dimension (shared critic), else ``(a, key)`` ``[*, n_a, n_out]`` = head([z_i, m]).

The GRU follows BenchMARL's ``is_rnn`` protocol (as its ``GruConfig``): BenchMARL primes the hidden state and
stores whole sequences. With one batch dim (collection, evaluation) it steps once from the stored state (zeroed
where ``is_init``) and writes ``("next", a, hidden)``; with two (``[sequences, time]``, in the losses and
in on-policy ``process_batch``) it unrolls over time from zeros, resetting where ``is_init``, with
backpropagation through the sequence.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional

import torch
from benchmarl.models.common import Model, ModelConfig
from tensordict import TensorDictBase
from torch import nn
from torchrl.data import Composite, Unbounded

from ..checkpoint import load_checkpoint
from ..edges import mask_to_edges
from ..modules.frame import FRAMES, EgocentricFrame, sensing_range
from ..modules.networks import HGATCore

_BASE_ARGS = ("input_spec", "output_spec", "agent_group", "input_has_agent_dim", "n_agents", "centralised",
              "share_params", "device", "action_spec", "model_index", "is_critic")


class _Features(nn.Module):
    """Stands in for the core's recurrent unit so that :class:`HGATCore` returns its features ``x``."""

    gru = False

    def forward(self, x: torch.Tensor, h=None):
        return x, None


class Hgat(Model):
    """The BenchMARL model of :class:`HgatConfig` (see the module docstring for keys and shapes)."""

    def __init__(self, hidden: int, heads: int, n_hops: int, obs_hgat: bool, comm: bool, gru: bool, attn_impl: str,
                 frame: str, attention: str, entity_dims: Dict[str, int], observes: Dict[str, List[str]],
                 state_scale: Optional[Dict[str, list]], sensing_range: Optional[float], **kwargs) -> None:
        super().__init__(**{k: kwargs.pop(k) for k in _BASE_ARGS})
        a = self.agent_group
        if not self.share_params:
            raise ValueError("Hgat shares its parameters across a group's agents (that makes it size-free): "
                             "set share_policy_params / share_param_critic to True")
        if not self.input_has_agent_dim:
            raise ValueError("Hgat reads the entity layout of each agent group, not a global state: use a task "
                             "without state_spec")
        if not entity_dims or a not in (observes or {}):
            raise ValueError(f"HgatConfig lacks the entity layout of group {a!r}: build it with "
                             f"HgatConfig.for_task(task, ...)")
        if frame not in FRAMES:
            raise ValueError(f"HgatConfig.frame must be one of {FRAMES}, got {frame!r}")
        if attention not in ("sparse", "dense"):
            raise ValueError(f"HgatConfig.attention must be one of ('sparse', 'dense'), got {attention!r}")
        self.sparse = attention == "sparse"
        n_out = self.output_leaf_spec.shape[-1]
        groups = [a] + [g for g in observes[a] if g != a]
        ego = None
        if frame == "egocentric":
            if state_scale is None:
                raise ValueError("HgatConfig(frame='egocentric') lacks the task's state_scale: build it with "
                                 "HgatConfig.for_task(task, ...)")
            ego = EgocentricFrame(a, {g: entity_dims[g] for g in groups}, state_scale, sensing_range)
        core = HGATCore(a, entity_dims, observes[a], n_out, hidden, heads, n_hops, obs_hgat, comm, gru, attn_impl,
                        ego)
        # the egocentric frame reads the raw states: ("entities", g) undone to (s * scale + loc)
        for g in (core.entity_groups if ego is not None else []):
            loc, scale = (torch.as_tensor(x, dtype=torch.float32) for x in state_scale[g])
            self.register_buffer(f"state_loc_{g}", loc.to(self.device), persistent=False)
            self.register_buffer(f"state_scale_{g}", scale.to(self.device), persistent=False)
        self.recurrent, core.recurrent = core.recurrent, _Features()
        self.core = core.to(self.device)
        if self.centralised:  # pooled critic head
            self.recurrent.head = nn.Linear(hidden * (2 if self.output_has_agent_dim else 1), n_out)
        self.recurrent.to(self.device)
        self.gru, self.hidden = gru, hidden
        self.hidden_name = (a, f"_hidden_hgat_{self.model_index}")
        self.in_keys = ([("entities", g) for g in core.entity_groups] + [(a, "obs_mask", g) for g in core.obs_groups]
                        + ([(a, "comm_mask", a)] if comm else []) + ([self.hidden_name, "is_init"] if gru else []))

    def _recurrent(self, td: TensorDictBase, x: torch.Tensor) -> torch.Tensor:
        """``x [*, n_a, D] -> z [*, n_a, hidden]``: Linear + ReLU, one GRU step, or a GRU unroll over time."""
        cell = self.recurrent.cell
        if not self.gru:
            return cell(x)
        batch = x.shape[:-2]
        is_init = td.get("is_init")
        if len(batch) == 1:  # one step from the stored state
            h = td.get(self.hidden_name, None)
            h = x.new_zeros(*x.shape[:-1], self.hidden) if h is None else h.masked_fill(is_init.unsqueeze(-1), 0.0)
            z = cell(x.flatten(0, -2), h.flatten(0, -2)).unflatten(0, x.shape[:-1])
            td.set(("next", *self.hidden_name), z)
            return z
        h, zs = x.new_zeros(*batch[:-1], x.shape[-2], self.hidden), []
        for t in range(batch[-1]):  # time is the last batch dim: [sequences, time]
            h = h.masked_fill(is_init[..., t, :].unsqueeze(-1), 0.0)
            h = cell(x[..., t, :, :].flatten(0, -2), h.flatten(0, -2)).unflatten(0, h.shape[:-1])
            zs.append(h)
        return torch.stack(zs, dim=-3)

    def core_inputs(self, tensordict: TensorDictBase) -> tuple[dict, dict, Optional[torch.Tensor]]:
        """The core's ``(states {g: [*, n_g, d_g]}, obs_masks {g: [*, n_a, n_g]}, comm_mask [*, n_a, n_a] | None)``:
        ``("entities", g)`` as they are (absolute frame) or unscaled to the env's units (egocentric), and the masks."""
        a = self.agent_group
        states = {g: tensordict.get(("entities", g)) for g in self.core.entity_groups}
        if self.core.frame is not None:
            states = {g: s * getattr(self, f"state_scale_{g}") + getattr(self, f"state_loc_{g}")
                      for g, s in states.items()}
        obs_masks = {g: tensordict.get((a, "obs_mask", g)) for g in self.core.obs_groups}
        comm_mask = tensordict.get((a, "comm_mask", a)) if self.core.comm is not None else None
        return states, obs_masks, comm_mask

    def features(self, states: dict, obs_masks: dict, comm_mask: Optional[torch.Tensor],
                 keep_all: bool = False) -> torch.Tensor:
        """The core's features ``x [*, n_a, D]`` of :meth:`core_inputs`. The core drops the entities nobody observes
        (they change no output) and, with ``attention="sparse"``, attends over the masks' True entries (neighbour
        lists); ``keep_all``: every entity, dense (``torch.vmap`` cannot take their data-dependent number)."""
        if keep_all:
            return self.core(states, obs_masks, comm_mask, return_attention=True)[0]
        if not self.sparse:
            return self.core(states, obs_masks, comm_mask)[0]
        batch = states[self.agent_group].shape[:-2]  # neighbour lists index one batch dim
        states = {g: s.flatten(0, -3) for g, s in states.items()}
        obs_masks = {g: mask_to_edges(m.flatten(0, -3)) for g, m in obs_masks.items()}
        comm_mask = None if comm_mask is None else mask_to_edges(comm_mask.flatten(0, -3))
        return self.core(states, obs_masks, comm_mask)[0].unflatten(0, batch)

    def _forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        states, obs_masks, comm_mask = self.core_inputs(tensordict)
        # torchrl's GAE vmaps the critic over the root and "next" entries: there every entity is kept
        vmapped = torch._C._functorch.is_batchedtensor(next(iter(states.values())))
        x = self.features(states, obs_masks, comm_mask, keep_all=vmapped)
        z = self._recurrent(tensordict, x)
        if not self.centralised:
            out = self.recurrent.head(z)
        elif self.output_has_agent_dim:
            pooled = z.mean(-2, keepdim=True).expand_as(z)
            out = self.recurrent.head(torch.cat([z, pooled], -1))
        else:
            out = self.recurrent.head(z.mean(-2))
        tensordict.set(self.out_key, out)
        return tensordict


@dataclass
class HgatConfig(ModelConfig):
    """Config of :class:`Hgat`: ``hidden``, ``heads``, ``n_hops``, the ablations ``obs_hgat``, ``comm``, ``gru`` and
    ``frame`` (egocentric, the default of ``model.frame`` for HGAT networks, | absolute) as ``model.*`` of
    docs/network.md; ``attention``: ``sparse`` (attention over the masks' True entries, outside ``torch.vmap``) or
    ``dense`` (masked attention over ``[*, n_a, n_g]``), the same outputs; ``entity_dims {g: d_g}``, ``observes
    {a: [g, ...]}``, ``state_scale {g: (loc, scale)}`` and ``sensing_range``, the task's entity layout, filled by
    :meth:`for_task`."""

    hidden: int = 256
    heads: int = 4
    n_hops: int = 1
    obs_hgat: bool = True
    comm: bool = True
    gru: bool = True
    attn_impl: str = "auto"
    frame: str = "egocentric"
    attention: str = "sparse"
    entity_dims: Optional[Dict[str, int]] = None
    observes: Optional[Dict[str, List[str]]] = None
    state_scale: Optional[Dict[str, list]] = None
    sensing_range: Optional[float] = None

    @classmethod
    def for_task(cls, task, **config) -> "HgatConfig":
        """The config with ``task``'s entity layout (read from a one-world env of it) and ``config``'s fields."""
        env = task.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
        spec = env.full_observation_spec
        observes = {a: list(spec[(a, "obs_mask")].keys()) for a in env.group_map}
        groups = sorted({g for a in env.group_map for g in [a, *observes[a]]})
        scale = {g: [t.tolist() for t in loc_scale] for g, loc_scale in env.state_scale().items() if g in groups}
        return cls(**config, entity_dims={g: spec[(g, "state")].shape[-1] for g in groups}, observes=observes,
                   state_scale=scale, sensing_range=sensing_range(env))

    @staticmethod
    def associated_class():
        return Hgat

    @property
    def is_rnn(self) -> bool:
        return self.gru

    def get_model_state_spec(self, model_index: int = 0) -> Composite:
        """``{"_hidden_hgat_<model_index>": [hidden]}`` with ``gru`` (BenchMARL adds the batch and agent dims)."""
        if not self.gru:
            return Composite()
        return Composite({f"_hidden_hgat_{model_index}": Unbounded(shape=(self.hidden,))})


def load_hgat_weights(module: nn.Module, checkpoint) -> dict[str, list[str]]:
    """Copy a torchrl_hgat checkpoint's weights into every :class:`Hgat` inside ``module`` (e.g. an experiment's
    ``policy``, or a loss) where the parameter's name and shape agree; the rest keep their values.

    ``checkpoint``: a path, or the dict :func:`~torchrl_hgat.checkpoint.load_checkpoint` returns. An ``hgat_vb``
    network loads into policies and Q-networks; of an ``hgat_ac`` network, the actor loads into policies and the
    critic into critics (its pooled head does not agree, so it stays). Returns ``{"loaded": [...], "skipped":
    [...]}`` of ``"group/parameter"`` names. BenchMARL's target copies update from the loaded weights at their
    next update.
    """
    state = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint)
    report = {"loaded": [], "skipped": []}
    for model in module.modules():
        if not isinstance(model, Hgat):
            continue
        saved = state["networks"][model.agent_group]
        prefix = "" if any(k.startswith("core.") for k in saved) else ("critic." if model.is_critic else "actor.")
        saved = {k[len(prefix):].replace("core.recurrent.", "recurrent.", 1): v for k, v in saved.items()
                 if k.startswith(prefix)}
        with torch.no_grad():
            for name, tensor in model.state_dict(keep_vars=True).items():
                ok = name in saved and saved[name].shape == tensor.shape
                if ok:
                    tensor.copy_(saved[name])
                report["loaded" if ok else "skipped"].append(f"{model.agent_group}/{name}")
    return report
