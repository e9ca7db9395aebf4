"""Neighbour lists from positions, without an N × M matrix: a cell list in plain torch (docs/contract.md §3's rule).

An edge list is a :class:`Edges` ``(world, recv, send)`` of int64 ``[E]`` tensors: receiver ``recv`` of world
``world`` is within range of sender ``send`` (indices inside their groups). :func:`radius_edges` finds them from
positions; :func:`edges_to_mask` and :func:`mask_to_edges` convert to and from the dense boolean masks (those three
live in :mod:`torchrl_hgat.edges`, shared with the networks, and are importable from here).
:class:`RangeNeighbours` is a mask rule of distance thresholds as neighbour lists (predator–prey, VMAS), and
:func:`resolve_masks` an env's ``masks="auto"|"dense"|"none"`` argument.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from torchrl_hgat.edges import Edges, edges_to_mask, mask_to_edges

__all__ = ["Edges", "RangeNeighbours", "edges_to_mask", "mask_to_edges", "radius_edges", "resolve_masks",
           "self_edges"]

_OFFSETS = torch.tensor([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])


def radius_edges(recv_pos: torch.Tensor, send_pos: torch.Tensor, radius: float) -> Edges:
    """Every pair with ``|recv_i - send_j| < radius`` (strict, as the envs' masks) in each world.

    recv_pos ``[B, n, 2]``, send_pos ``[B, m, 2]`` (any real coordinates). Senders are binned into square cells of
    side ``radius``; a receiver is compared only with the senders of the 3 × 3 cells around its own, so the work is
    O(n + m + candidates) with no ``[B, n, m]`` temporary. Distances use the envs' rule
    (:func:`~torchrl_hgat.envs.squared_distance`: ``dx² + dy²`` in the positions' dtype), so the edges are exactly
    the True entries of the dense mask.
    """
    B, n, m = recv_pos.shape[0], recv_pos.shape[-2], send_pos.shape[-2]
    device = recv_pos.device
    if n == 0 or m == 0 or B == 0:
        empty = torch.zeros(0, dtype=torch.long, device=device)
        return Edges(empty, empty, empty)
    lo = torch.minimum(recv_pos.reshape(-1, 2).amin(0), send_pos.reshape(-1, 2).amin(0))
    cell_r = ((recv_pos - lo) / radius).floor().long() + 1  # cells 1..G-2, so the 3 × 3 block stays inside
    cell_s = ((send_pos - lo) / radius).floor().long() + 1
    side = int(torch.maximum(cell_r.amax(), cell_s.amax())) + 2
    worlds = torch.arange(B, device=device)
    key_s = (worlds.view(B, 1) * side + cell_s[..., 0]) * side + cell_s[..., 1]  # [B, m]
    sorted_keys, order = key_s.reshape(-1).sort()
    offsets = _OFFSETS.to(device)
    neighbour_cells = cell_r.unsqueeze(-2) + offsets  # [B, n, 9, 2]
    key_r = ((worlds.view(B, 1, 1) * side + neighbour_cells[..., 0]) * side + neighbour_cells[..., 1]).reshape(-1)
    n_cells = B * side * side
    if n_cells <= 16 * B * (n + m):  # a table of every cell's first sender and count
        per_cell = torch.bincount(sorted_keys, minlength=n_cells)
        start = (torch.cumsum(per_cell, 0) - per_cell).index_select(0, key_r)  # [B·n·9]
        count = per_cell.index_select(0, key_r)
    else:  # cells far outnumber the entities (a small radius in a wide world): binary search instead
        start = torch.searchsorted(sorted_keys, key_r)
        count = torch.searchsorted(sorted_keys, key_r, right=True) - start
    total = int(count.sum())
    pair_cell = torch.repeat_interleave(torch.arange(count.numel(), device=device), count, output_size=total)
    first = torch.cumsum(count, 0) - count
    slot = (start - first).index_select(0, pair_cell) + torch.arange(total, device=device)
    flat_send = order.index_select(0, slot)  # in [0, B·m)
    flat_recv = pair_cell // 9  # in [0, B·n)
    a = recv_pos.reshape(-1, 2).index_select(0, flat_recv)
    b = send_pos.reshape(-1, 2).index_select(0, flat_send)
    dx, dy = a[:, 0] - b[:, 0], a[:, 1] - b[:, 1]
    kept = (dx * dx + dy * dy < radius * radius).nonzero().squeeze(-1)
    flat_recv, flat_send = flat_recv.index_select(0, kept), flat_send.index_select(0, kept)
    world = flat_recv // n  # a pair's two ends are in one world
    return Edges(world, flat_recv - world * n, flat_send - world * m)


def self_edges(batch: int, n: int, device) -> Edges:
    """The self-loops ``(w, i, i)`` of ``n`` entities in each of ``batch`` worlds (the identity mask as edges)."""
    i = torch.arange(n, device=device)
    return Edges(torch.arange(batch, device=device).repeat_interleave(n), i.repeat(batch), i.repeat(batch))


@dataclass(frozen=True)
class RangeNeighbours:
    """A mask rule of distance thresholds as neighbour lists:
    ``rule({(g, "state"): [B, n_g, d_g], (g, "alive"): bool [B, n_g]}) -> {mask key: Edges}``.

    ``ranges``: ``((a, kind, g), r)`` per mask key: agent i of a links entity j of g when ``|x_i - x_j| < r``
    (positions: the first two state entries; ``r`` may be ``math.inf``), or, where ``r`` is None, when j is i itself
    (the identity; g = a). ``alive``: the groups with a bool ``(g, "alive")`` ``[B, n_g]``; a dead entity is at
    neither end of any edge. The edges are exactly the True entries of the dense masks an env builds by this rule.
    ``rule(tensors, keys)`` builds only the mask keys ``keys`` (a network reads its own group's).
    """

    ranges: tuple[tuple[tuple[str, str, str], float | None], ...]
    alive: tuple[str, ...] = ()

    @property
    def mask_keys(self) -> tuple:
        return tuple(key for key, _ in self.ranges)

    @property
    def in_keys(self) -> tuple:
        groups = dict.fromkeys(g for (a, _, s), _ in self.ranges for g in (a, s))
        return (*((g, "state") for g in groups), *((g, "alive") for g in self.alive))

    def __call__(self, tensors, keys=None) -> dict[tuple, Edges]:
        out = {}
        for (a, kind, g), radius in self.ranges:
            if keys is not None and (a, kind, g) not in keys:
                continue
            recv, send = tensors[(a, "state")], tensors[(g, "state")]
            if radius is None:
                edges = self_edges(recv.shape[0], recv.shape[-2], recv.device)
            else:
                edges = radius_edges(recv[..., :2], send[..., :2], radius)
            keep = None  # the edges whose two ends are alive
            for group, index in zip((a, g), edges.flat(recv.shape[-2], send.shape[-2])):
                if group in self.alive:
                    alive = tensors[(group, "alive")].reshape(-1)[index]
                    keep = alive if keep is None else keep & alive
            out[(a, kind, g)] = edges if keep is None else edges.keep(keep)
        return out


def resolve_masks(masks: str, entries: int) -> str:
    """An env's ``masks`` argument as ``"dense"`` or ``"none"``: ``"auto"`` is dense while ``entries`` (agents ×
    entities of one world, the size of its observation masks) is at most UAV recon's ``AUTO_DENSE_MAX`` (2^18), none
    above. ``ValueError`` naming ``masks`` and the allowed values for any other value."""
    from .uav_recon import AUTO_DENSE_MAX, MASK_MODES  # that module imports this one

    if masks not in MASK_MODES:
        raise ValueError(f"masks must be one of {MASK_MODES}, got {masks!r}")
    if masks == "auto":
        return "dense" if entries <= AUTO_DENSE_MAX else "none"
    return masks
