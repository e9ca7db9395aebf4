"""Neighbour lists: the :class:`Edges` that the envs' neighbour rules give and the attention reads, and their
conversions to and from dense boolean masks. Plain torch, so that the envs and the networks share it and neither
imports the other (docs/contract.md §1)."""
from __future__ import annotations

from typing import NamedTuple

import torch


class Edges(NamedTuple):
    """``(world, recv, send)`` int64 ``[E]`` each, sorted by world then receiver: receiver ``recv`` of world
    ``world`` links sender ``send`` (indices inside their groups)."""

    world: torch.Tensor
    recv: torch.Tensor
    send: torch.Tensor

    def __len__(self) -> int:  # the number of edges, not of fields
        return self.world.numel()

    def flat(self, n_recv: int, n_send: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Receiver and sender indices in the batch-flattened ``[B·n_recv]`` / ``[B·n_send]`` rows."""
        return self.world * n_recv + self.recv, self.world * n_send + self.send

    def keep(self, selected: torch.Tensor) -> Edges:
        """The edges where bool ``selected [E]`` is True."""
        index = selected.nonzero().squeeze(-1)
        return Edges(*(x.index_select(0, index) for x in self))


def mask_to_edges(mask: torch.Tensor) -> Edges:
    """The True entries of a bool mask ``[B, n, m]`` as edges (sorted by world, receiver, sender)."""
    world, recv, send = mask.nonzero(as_tuple=True)
    return Edges(world, recv, send)


def edges_to_mask(edges: Edges, batch: int, n: int, m: int) -> torch.Tensor:
    """The dense bool mask ``[batch, n, m]`` of ``edges``."""
    mask = torch.zeros(batch, n, m, dtype=torch.bool, device=edges.world.device)
    mask[edges.world, edges.recv, edges.send] = True
    return mask
