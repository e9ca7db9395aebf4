"""Egocentric inputs (``model.frame=egocentric``, docs/network.md §2): what an agent reads in its own frame.

An entity's absolute position is never an input. Each entity is encoded from its *frame-free* features
(:meth:`EgocentricFrame.features`), and each (receiver, sender) pair adds its *relative* features
(:meth:`EgocentricFrame.relative`) to the sender's key and value inside the attention
(:func:`~torchrl_hgat.modules.hgat.relative_attention`, :func:`~torchrl_hgat.modules.hgat.edge_attention`).
Positions and ranges are in units of the sensing range R, which does not grow with the world.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import torch
from torch import nn

FRAMES = ("absolute", "egocentric")

N_BORDERS = 4
"""Border features per entity: distances to the walls x = lo, x = hi, y = lo, y = hi."""
N_REL_POS = 3
"""Relative position features per pair: Δx/R, Δy/R, |Δp|/R."""


def sensing_range(env) -> float | None:
    """The env's observation range ``env.obs_range`` where it is finite, else None (see :class:`EgocentricFrame`)."""
    r = getattr(env, "obs_range", None)
    return float(r) if r is not None and math.isfinite(r) else None


class EgocentricFrame(nn.Module):
    """The egocentric features of agent group ``group`` and of the entity groups it reads.

    Args:
        group: the receiving agent group a.
        state_dims: ``{g: d_g}``; states are ``(x, y, *rest)`` (rest: ``(vx, vy)`` for agents, empty for PoIs).
        state_scale: ``{g: (loc [d_g], scale [d_g])}`` of ``env.state_scale()``: the world is
            ``[loc − scale, loc + scale]`` on x and y, ``rest`` is scaled as ``(rest − loc) / scale`` (v / v_max).
        sensing_range: R, the unit of distances (the env's observation range); None: the smallest half side
            of the world (for envs that observe everything, e.g. VMAS simple_tag).

    Buffers are not persistent (derived from the env): a checkpoint built on one world size runs on any other.
    """

    def __init__(self, group: str, state_dims: Mapping[str, int], state_scale: Mapping[str, tuple],
                 sensing_range: float | None = None) -> None:
        super().__init__()
        missing = [g for g in state_dims if g not in state_scale]
        if missing:
            raise ValueError(f"frame='egocentric' needs the state scale (env.state_scale()) of the groups {missing}")
        self.group, self.state_dims = group, dict(state_dims)
        halves = []
        for g in state_dims:
            loc, scale = (torch.as_tensor(x, dtype=torch.float32) for x in state_scale[g])
            self.register_buffer(f"lo_{g}", loc[:2] - scale[:2], persistent=False)
            self.register_buffer(f"hi_{g}", loc[:2] + scale[:2], persistent=False)
            self.register_buffer(f"rest_loc_{g}", loc[2:], persistent=False)
            self.register_buffer(f"rest_scale_{g}", scale[2:], persistent=False)
            halves.append(float(scale[:2].min()))
        self.sensing_range = float(sensing_range) if sensing_range is not None else min(halves)
        if not self.sensing_range > 0:
            raise ValueError(f"sensing_range must be > 0, got {self.sensing_range}")

    def feature_dim(self, g: str) -> int:
        """Size of :meth:`features` of group ``g``: ``d_g − 2 + 4``."""
        return self.state_dims[g] - 2 + N_BORDERS

    def rel_dim(self, g: str | None) -> int:
        """Size of :meth:`relative` for senders of group ``g`` (None: positions only, for messages)."""
        same = g is not None and self.state_dims[g] == self.state_dims[self.group]
        return N_REL_POS + (self.state_dims[self.group] - 2 if same else 0)

    def border(self, g: str, pos: torch.Tensor) -> torch.Tensor:
        """pos ``[*, 2]`` -> ``[*, 4]``: ``clamp((x − x_lo, x_hi − x, y − y_lo, y_hi − y) / R, 0, 1)``."""
        lo, hi = getattr(self, f"lo_{g}"), getattr(self, f"hi_{g}")
        d = torch.stack([pos[..., 0] - lo[0], hi[0] - pos[..., 0], pos[..., 1] - lo[1], hi[1] - pos[..., 1]], -1)
        return (d / self.sensing_range).clamp(0.0, 1.0)

    def features(self, g: str, state: torch.Tensor) -> torch.Tensor:
        """state ``[*, d_g]`` -> ``[*, d_g + 2]``: ``[(rest − loc) / scale ‖ border(x, y)]``, no absolute position."""
        rest = (state[..., 2:] - getattr(self, f"rest_loc_{g}")) / getattr(self, f"rest_scale_{g}")
        return torch.cat([rest, self.border(g, state[..., :2])], -1)

    def relative(self, receiver: torch.Tensor, sender: torch.Tensor, g: str | None) -> torch.Tensor:
        """Sender's state relative to the receiver's, broadcast: ``[*, d_a]``, ``[*, d_g]`` -> ``[*, rel_dim(g)]``.

        ``(Δx, Δy, |Δp|) / R`` with ``Δp = p_sender − p_receiver``; then, when the sender's group has the receiver's
        state size, ``(rest_sender − rest_receiver) / scale_a`` (Δv / v_max of the receiver's group).
        """
        dp = (sender[..., :2] - receiver[..., :2]) / self.sensing_range
        parts = [dp, (dp[..., :1].square() + dp[..., 1:].square()).sqrt()]
        if self.rel_dim(g) > N_REL_POS:
            parts.append((sender[..., 2:] - receiver[..., 2:]) / getattr(self, f"rest_scale_{self.group}"))
        return torch.cat(parts, -1)
