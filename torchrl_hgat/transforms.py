"""The paper's baseline input as a TorchRL transform: each agent's padded observation vector.

Paper Sec. 6.1: "each agent concatenates all local states in its observation into a vector, while padding 0
for unobserved entities". :class:`PaddedObservation` writes, for every agent group ``a``,
``(a, "padded_obs")`` float ``[B, n_a, D_a]`` from the entity states and the observation masks of
docs/contract.md §2: one slot per entity of the world, the agent's own state first, then the other agents of
its group in index order, then every entity of each other observed group in index order; an entity outside
the agent's observation mask (``obs_mask``) is zeros. ``D_a`` grows with the numbers of entities, so a
network reading it is tied to the sizes it was trained at (the paper's point against such baselines).
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import Transform


def padded_layout(spec, group: str, obs_groups) -> list[tuple[str, int, int]]:
    """``[(entity group, slots, state size)]`` of ``group``'s padded vector in slot order, from an
    observation ``spec`` holding ``(g, "state")``: the agent itself (1 slot), its companions (n_a - 1, where
    the group observes its own group), then each other observed group (n_g)."""
    n_a, d_a = spec[(group, "state")].shape[-2:]
    layout = [(group, 1, d_a)] + ([(group, n_a - 1, d_a)] if group in obs_groups else [])
    return layout + [(g, *spec[(g, "state")].shape[-2:]) for g in obs_groups if g != group]


def padded_size(env, group: str) -> int:
    """``D_a``, the length of ``group``'s padded observation vector in ``env``."""
    spec = env.full_observation_spec
    return sum(n * d for _, n, d in padded_layout(spec, group, list(spec[(group, "obs_mask")].keys())))


def others(n: int, device=None) -> torch.Tensor:
    """``[n, n - 1]`` int64: row i lists every index but i, in order."""
    full = torch.arange(n, device=device).expand(n, n)
    return full[~torch.eye(n, dtype=torch.bool, device=device)].reshape(n, n - 1)


class PaddedObservation(Transform):
    """Writes ``(a, "padded_obs")`` ``[B, n_a, D_a]`` for each agent group ``a`` of ``groups`` (see the module
    docstring), at reset and after every step.

    Args:
        groups: the agent groups (e.g. ``env.group_map``).
        state_scale: ``{g: (loc, scale)}`` (``env.state_scale()``) to map states to about [-1, 1] before
            padding (unobserved slots stay 0), or None for the raw states.
    """

    def __init__(self, groups, obs_groups: dict[str, list[str]], state_scale: dict | None = None) -> None:
        self.groups, self.obs_groups = list(groups), {a: list(obs_groups[a]) for a in groups}
        in_keys = sorted({(g, "state") for a in self.groups for g in [a, *self.obs_groups[a]]})
        in_keys += [(a, "obs_mask", g) for a in self.groups for g in self.obs_groups[a]]
        super().__init__(in_keys=in_keys, out_keys=[(a, "padded_obs") for a in self.groups])
        self.state_scale = {g: tuple(torch.as_tensor(v, dtype=torch.float32) for v in ls)
                            for g, ls in (state_scale or {}).items()}

    @classmethod
    def from_env(cls, env, groups=None, normalize_states: bool = True) -> "PaddedObservation":
        """For ``groups`` (all of ``env.group_map`` when None), read from the specs of ``env``."""
        spec = env.full_observation_spec
        groups = list(env.group_map) if groups is None else list(groups)
        for a in groups:
            if (a, "obs_mask") not in spec.keys(True):
                raise ValueError(f"the padded vector reads the env's masks, and the env emits none for group {a!r}: "
                                 "run it with env.masks=dense (its size grows as N·(N + n) per agent)")
        return cls(groups, {a: list(spec[(a, "obs_mask")].keys()) for a in groups},
                   env.state_scale() if normalize_states else None)

    def _state(self, td: TensorDictBase, g: str) -> torch.Tensor:
        s = td.get((g, "state"))
        if g in self.state_scale:
            loc, scale = self.state_scale[g]
            s = (s - loc.to(s.device)) / scale.to(s.device)
        return s

    def padded(self, td: TensorDictBase, a: str) -> torch.Tensor:
        own = self._state(td, a)  # [*, n_a, d_a]
        n_a = own.shape[-2]
        parts = [own]
        for g in self.obs_groups[a]:
            s, mask = self._state(td, g), td.get((a, "obs_mask", g))  # [*, n_g, d_g], [*, n_a, n_g]
            slots = s.unsqueeze(-3) * mask.unsqueeze(-1).to(s.dtype)  # [*, n_a, n_g, d_g]
            if g == a:  # the agent itself is in the first slot: keep its companions only
                idx = others(n_a, s.device).expand(*slots.shape[:-3], n_a, n_a - 1)
                slots = slots.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, s.shape[-1]))
            parts.append(slots.flatten(-2))
        return torch.cat(parts, -1)

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        for a in self.groups:
            next_tensordict.set((a, "padded_obs"), self.padded(next_tensordict, a))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for a in self.groups:
            size = sum(n * d for _, n, d in padded_layout(observation_spec, a, self.obs_groups[a]))
            observation_spec[(a, "padded_obs")] = Unbounded(shape=(*observation_spec[(a, "state")].shape[:-1], size),
                                                            dtype=torch.float32, device=observation_spec.device)
        return observation_spec
