"""Hierarchical graph attention (paper Sec. 5.1, Figures 3-4) on plain tensors.

Shapes use ``B`` for the (flattened) batch, ``n_a`` for the receiving agents, ``n_l`` for the members
of a sending group ``l``, ``H`` for the hidden size and ``h`` for the number of heads.
"""
from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from ..edges import Edges

ATTN_IMPLS = ("auto", "manual", "sdpa")
# the CSR tensors of edge_attention's "csr" kernels are built from valid edge lists on every call: torch's notices that
# sparse CSR is in beta and that its invariant checks are off say nothing to a user of this module
warnings.filterwarnings("ignore", message="Sparse CSR tensor support is in beta state")
warnings.filterwarnings("ignore", message="Sparse invariant checks are implicitly disabled")


def resolve_impl(impl: str, q: torch.Tensor) -> str:
    """``"auto"``: the hand-written attention for bf16 on the CPU when gradients flow, SDPA otherwise.

    (benchmarks/model_throughput.py: on this CPU SDPA is faster in fp32 and in bf16 inference, but its
    bf16 backward is several times slower than the hand-written one.)
    """
    if impl != "auto":
        return impl
    slow_sdpa = q.device.type == "cpu" and q.dtype == torch.bfloat16 and q.requires_grad
    return "manual" if slow_sdpa else "sdpa"


def masked_attention(
    q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor, impl: str = "auto"
) -> torch.Tensor:
    """Scaled dot-product attention with a boolean mask; all-False rows give zeros.

    q ``[B, h, n_a, d]``, k and v ``[B, h, n_l, d]``, mask bool ``[B, n_a, n_l]`` -> ``[B, h, n_a, d]``.
    ``impl="manual"`` is the hand-written version, ``"sdpa"`` calls
    ``torch.nn.functional.scaled_dot_product_attention``, ``"auto"`` picks by :func:`resolve_impl`.
    """
    if resolve_impl(impl, q) == "sdpa":
        return F.scaled_dot_product_attention(q, k, v, attn_mask=mask.unsqueeze(-3))
    return attention_weights(q, k, mask) @ v


def attention_weights(q: torch.Tensor, k: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Masked softmax weights ``[B, h, n_a, n_l]``; zero where the mask is False (whole row if all False)."""
    scores = (q @ k.transpose(-1, -2)) * (1.0 / math.sqrt(q.shape[-1]))
    m = mask.unsqueeze(-3)
    scores = scores.masked_fill(~m, torch.finfo(scores.dtype).min)
    return torch.softmax(scores, dim=-1) * m


def relative_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, mask: torch.Tensor, rel: torch.Tensor,
                       rel_key: torch.Tensor, rel_value: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Masked attention whose keys and values depend on the pair: ``k_ij = k_j + U_k r_ij``, ``v_ij = v_j + U_v r_ij``.

    q ``[*, h, n_a, d]``, k and v ``[*, h, n_l, d]``, mask bool ``[*, n_a, n_l]``, rel ``[*, n_a, n_l, c]`` (the
    pair's relative features), rel_key and rel_value ``[c, h, d]`` (U_k, U_v per head). Returns the output
    ``[*, h, n_a, d]`` and the weights ``[*, h, n_a, n_l]`` (zero outside the mask; all-False rows give zeros).
    Exact, without forming the ``[*, n_a, n_l, H]`` pairs: ``q_i·k_ij = q_i·k_j + (U_kᵀ q_i)·r_ij`` and
    ``Σ_j α_ij v_ij = Σ_j α_ij v_j + U_v Σ_j α_ij r_ij``.
    """
    q_rel = torch.einsum("...hid,chd->...hic", q, rel_key)  # [*, h, n_a, c]
    scores = (q @ k.transpose(-1, -2) + torch.einsum("...hic,...ijc->...hij", q_rel, rel.to(q_rel.dtype)))
    scores = scores * (1.0 / math.sqrt(q.shape[-1]))
    m = mask.unsqueeze(-3)
    w = torch.softmax(scores.masked_fill(~m, torch.finfo(scores.dtype).min), dim=-1) * m
    rel_mean = torch.einsum("...hij,...ijc->...hic", w, rel.to(w.dtype))  # [*, h, n_a, c]
    return w @ v + torch.einsum("...hic,chd->...hid", rel_mean, rel_value.to(w.dtype)), w


EDGE_IMPLS = ("auto", "gather", "csr")


class _EdgeGraph:
    """An edge list ``recv, send`` int64 ``[E]`` (receivers non-decreasing) as the CSR layout of the ``[R, S]``
    matrix whose nonzeros are the edges (:func:`_sddmm`, :func:`_spmm`), and of its transpose, built when first used
    (the backward)."""

    def __init__(self, recv: torch.Tensor, send: torch.Tensor, n_recv: int, n_send: int):
        self.recv, self.send, self.shape = recv, send, (n_recv, n_send)
        self.crow = _row_offsets(recv, n_recv)
        self._transpose = None

    def transpose(self) -> tuple[_EdgeGraph, torch.Tensor]:
        """The graph of the transposed matrix and the permutation of the edges into its order."""
        if self._transpose is None:
            order = torch.argsort(self.send, stable=True)
            self._transpose = _EdgeGraph(self.send[order], self.recv[order], *self.shape[::-1]), order
        return self._transpose


def _row_offsets(rows: torch.Tensor, n_rows: int) -> torch.Tensor:
    return torch.cat([rows.new_zeros(1), torch.bincount(rows, minlength=n_rows).cumsum(0)])


def _sddmm(a: torch.Tensor, b: torch.Tensor, graph: _EdgeGraph) -> torch.Tensor:
    """``[h, E]``: ``a[:, recv[e]] · b[:, send[e]]`` for a ``[h, R, d]``, b ``[h, S, d]`` (no ``[E, d]`` gathers)."""
    h, E = a.shape[0], graph.recv.numel()
    pattern = torch.sparse_csr_tensor(graph.crow.expand(h, -1), graph.send.expand(h, -1), a.new_zeros(h, E),
                                      (h, *graph.shape))
    return torch.sparse.sampled_addmm(pattern, a, b.transpose(-1, -2), beta=0.0).values()


def _spmm(values: torch.Tensor, b: torch.Tensor, graph: _EdgeGraph) -> torch.Tensor:
    """``[h, R, d]``: ``Σ_e values[:, e] b[:, send[e]]`` into row ``recv[e]``, for values ``[h, E]``, b ``[h, S, d]``."""
    return torch.stack([torch.sparse_csr_tensor(graph.crow, graph.send, w, graph.shape) @ x
                        for w, x in zip(values, b)])


class _EdgeDot(torch.autograd.Function):
    """:func:`_sddmm` with its gradients as :func:`_spmm` on the graph and its transpose."""

    @staticmethod
    def forward(ctx, a, b, graph):
        ctx.save_for_backward(a, b)
        ctx.graph = graph
        return _sddmm(a, b, graph)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        a, b = ctx.saved_tensors
        graph_t, order = ctx.graph.transpose()
        grad = grad.contiguous()
        return _spmm(grad, b, ctx.graph), _spmm(grad[:, order], a, graph_t), None


class _EdgeSum(torch.autograd.Function):
    """:func:`_spmm` with its gradients as :func:`_sddmm` and :func:`_spmm` on the transposed graph."""

    @staticmethod
    def forward(ctx, values, b, graph):
        ctx.save_for_backward(values, b)
        ctx.graph = graph
        return _spmm(values, b, graph)

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        values, b = ctx.saved_tensors
        graph_t, order = ctx.graph.transpose()
        grad = grad.contiguous()
        return _sddmm(grad, b, ctx.graph), _spmm(values[:, order].contiguous(), grad, graph_t), None


def resolve_edge_impl(impl: str, q: torch.Tensor) -> str:
    """``"auto"``: the sparse-matrix kernels (``"csr"``) for fp32 on the CPU, the gathers (``"gather"``) otherwise."""
    if impl not in EDGE_IMPLS:
        raise ValueError(f"edge impl must be one of {EDGE_IMPLS}, got {impl!r}")
    if impl != "auto":
        return impl
    return "csr" if q.device.type == "cpu" and q.dtype == torch.float32 else "gather"


def edge_attention(q: torch.Tensor, k: torch.Tensor, v: torch.Tensor, recv: torch.Tensor, send: torch.Tensor,
                   rel: torch.Tensor | None = None, rel_key: torch.Tensor | None = None,
                   rel_value: torch.Tensor | None = None, impl: str = "auto") -> torch.Tensor:
    """Scaled dot-product attention over an edge list: segment softmax and scatter-sum, no dense mask.

    q ``[R, h, d]`` (the receivers of every world, flattened), k and v ``[S, h, d]`` (the senders), recv and send
    int64 ``[E]``, recv non-decreasing: receiver ``recv[e]`` attends to sender ``send[e]``. Returns ``[R, h, d]``; a
    receiver with no edge gets zeros, as an all-False row of :func:`masked_attention`. With ``rel [E, c]`` and
    ``rel_key``, ``rel_value [c, h, d]``, the keys and values of edge e are ``k + U_k rel[e]``, ``v + U_v rel[e]``
    (the sparse form of :func:`relative_attention`).

    ``impl``: ``"gather"`` forms each edge's query, key and value rows (``[E, h, d]``); ``"csr"`` computes the
    edges' dot products and the weighted sums as sparse-matrix products (``torch.sparse.sampled_addmm`` and CSR
    ``@``), without those rows; ``"auto"`` picks by :func:`resolve_edge_impl`. Both are exact to float rounding.
    The softmax and the weighted sums (and the whole ``"csr"`` kernel, which takes no bf16) run in fp32 for bf16
    inputs, in the inputs' dtype otherwise.
    """
    R, h = q.shape[0], q.shape[1]
    csr = resolve_edge_impl(impl, q) == "csr"
    wide = torch.promote_types(q.dtype, torch.float32)  # fp32 for bf16, the dtype itself otherwise
    if csr:
        graph = _EdgeGraph(recv, send, R, k.shape[0])
        heads_first = [x.transpose(0, 1).to(wide).contiguous() for x in (q, k, v)]  # [h, R | S, d]
        dot = _EdgeDot.apply(heads_first[0], heads_first[1], graph).t()  # [E, h]
    else:
        dot = (q.index_select(0, recv) * k.index_select(0, send)).sum(-1)
    if rel is not None:
        q_rel = torch.einsum("rhd,chd->rhc", q, rel_key)  # [R, h, c]
        dot = dot + (q_rel.index_select(0, recv) * rel.to(q_rel.dtype).unsqueeze(-2)).sum(-1)
    scores = dot.to(wide) * (1.0 / math.sqrt(q.shape[-1]))  # [E, h]
    index = recv.unsqueeze(-1).expand(-1, h)
    top = scores.new_full((R, h), float("-inf")).scatter_reduce(0, index, scores.detach(), "amax")
    weight = (scores - top.index_select(0, recv)).exp()
    weight = weight / weight.new_zeros(R, h).index_add(0, recv, weight).index_select(0, recv)
    if csr:
        out = _EdgeSum.apply(weight.t().contiguous(), heads_first[2], graph).transpose(0, 1).to(v.dtype)  # [R, h, d]
    else:
        out = (weight.unsqueeze(-1) * v.index_select(0, send).to(weight.dtype)).to(v.dtype)
        out = v.new_zeros(R, h, v.shape[-1]).index_add(0, recv, out)
    if rel is None:
        return out
    rel_weighted = weight.unsqueeze(-1) * rel.to(weight.dtype).unsqueeze(-2)  # [E, h, c]
    rel_mean = weight.new_zeros(R, h, rel.shape[-1]).index_add(0, recv, rel_weighted)
    return out + torch.einsum("rhc,chd->rhd", rel_mean, rel_value.to(weight.dtype)).to(v.dtype)


class FlatEdges(NamedTuple):
    """Edges as indices into the batch-flattened receivers ``recv [E]`` and a flat list of senders ``send [E]``."""

    recv: torch.Tensor
    send: torch.Tensor


def observed_senders(senders: torch.Tensor, edges: Edges, n_recv: int) -> tuple[torch.Tensor, FlatEdges]:
    """The sparse counterpart of :func:`observed_only`: keep only the senders some edge reaches.

    senders ``[B, n_l, D]``, ``edges`` over them -> ``[S, D]`` (S distinct senders of all worlds) and the edges
    re-indexed to that list (receivers flattened with ``n_recv`` per world).
    """
    recv, send = edges.flat(n_recv, senders.shape[-2])
    kept, send = torch.unique(send, return_inverse=True)
    return senders.reshape(-1, senders.shape[-1]).index_select(0, kept), FlatEdges(recv, send)


def observed_only(senders: torch.Tensor, mask: torch.Tensor, multiple: int = 1) -> tuple[torch.Tensor, torch.Tensor]:
    """Drop the entities that no receiver of their world observes (they cannot change any output).

    senders ``[*, n_l, D]`` (e.g. states), mask ``[*, n_a, n_l]`` -> ``[*, k, D]``, ``[*, n_a, k]`` with k the
    largest number of observed entities in a world (>= 1), rounded up to a ``multiple`` (at most n_l: fewer
    distinct shapes, e.g. for a compiled network); worlds with fewer are padded with unobserved ones. Returns the
    inputs unchanged when every entity is needed.
    """
    seen = mask.any(-2)
    k = max(int(seen.sum(-1).max()), 1)
    k = min(-(-k // multiple) * multiple, senders.shape[-2])
    if k == senders.shape[-2]:
        return senders, mask
    idx = torch.argsort((~seen).to(torch.uint8), dim=-1, stable=True)[..., :k]
    senders = senders.gather(-2, idx.unsqueeze(-1).expand(*idx.shape, senders.shape[-1]))
    mask = mask.gather(-1, idx.unsqueeze(-2).expand(*mask.shape[:-1], k))
    return senders, mask


class HGATLayer(nn.Module):
    """One HGAT layer for a receiving agent group (Figure 4).

    For each sending group ``l``: multi-head attention, query ``W_q^l x_i`` from the receiver's own
    embedding, keys ``W_k^l e_j`` and values ``W_v^l e_j`` computed once per sender, masked by
    ``mask_l [B, n_a, n_l]``; heads concatenated to ``e'^l_i [B, n_a, H]``; groups concatenated and
    passed through ``f_G`` (Linear + ReLU) -> ``[B, n_a, H]``.

    Args:
        query_dim: size of the receiver embedding.
        sender_dims: ``{group: embedding size}`` of the sending groups, in concatenation order.
        hidden: H, the output size and the size of each group's concatenated heads.
        heads: number of attention heads (H must be divisible by it).
        attn_impl: ``"auto"``, ``"manual"`` or ``"sdpa"`` (see :func:`masked_attention`).
        rel_dims: ``{group: c}`` for the sending groups whose keys and values also depend on the pair's relative
            features ``r_ij`` (egocentric frame): ``k_ij = W_k e_j + U_k r_ij``, ``v_ij = W_v e_j + U_v r_ij``
            (:func:`relative_attention`; the hand-written kernel).
        edge_impl: the kernel of neighbour-list masks, ``"auto"``, ``"gather"`` or ``"csr"`` (see
            :func:`edge_attention`); an attribute, so a built network's can be switched.
    """

    def __init__(
        self,
        query_dim: int,
        sender_dims: Mapping[str, int],
        hidden: int = 256,
        heads: int = 4,
        attn_impl: str = "auto",
        rel_dims: Mapping[str, int] | None = None,
        edge_impl: str = "auto",
    ) -> None:
        super().__init__()
        if edge_impl not in EDGE_IMPLS:
            raise ValueError(f"edge_impl must be one of {EDGE_IMPLS}, got {edge_impl!r}")
        if hidden % heads:
            raise ValueError(f"hidden={hidden} is not divisible by heads={heads}")
        if attn_impl not in ATTN_IMPLS:
            raise ValueError(f"attn_impl must be one of {ATTN_IMPLS}, got {attn_impl!r}")
        if not sender_dims:
            raise ValueError("HGATLayer needs at least one sending group")
        self.groups = list(sender_dims)
        self.hidden, self.heads, self.attn_impl, self.edge_impl = hidden, heads, attn_impl, edge_impl
        # all groups' query projections in one matmul; keys and values of a group in one matmul
        self.query = nn.Linear(query_dim, hidden * len(self.groups), bias=False)
        self.key_value = nn.ModuleDict(
            {g: nn.Linear(d, 2 * hidden, bias=False) for g, d in sender_dims.items()}
        )
        self.f_g = nn.Sequential(nn.Linear(hidden * len(self.groups), hidden), nn.ReLU())
        if rel_dims:  # U_k and U_v of a group in one bias-free Linear(c, 2H); absent in the absolute frame
            self.rel_key_value = nn.ModuleDict({g: nn.Linear(c, 2 * hidden, bias=False) for g, c in rel_dims.items()})

    def _rel_projections(self, g: str) -> tuple[torch.Tensor, torch.Tensor]:
        """U_k and U_v of group ``g`` as ``[c, h, d]`` each."""
        w = self.rel_key_value[g].weight  # [2H, c]
        return tuple(u.t().unflatten(-1, (self.heads, -1)) for u in w.chunk(2, dim=0))

    def _split_heads(self, x: torch.Tensor) -> torch.Tensor:
        """``[B, n, h*d]`` -> ``[B, h, n, d]``."""
        return x.unflatten(-1, (self.heads, -1)).transpose(-2, -3)

    def forward(
        self,
        query: torch.Tensor,
        senders: Mapping[str, torch.Tensor],
        masks: Mapping[str, torch.Tensor | Edges | FlatEdges],
        return_weights: bool = False,
        rel: Mapping[str, torch.Tensor] | None = None,
    ):
        """query ``[B, n_a, Dq]``, senders ``{l: [B, n_l, D_l]}``, masks ``{l: bool [B, n_a, n_l] | Edges}``.

        ``rel {l: [B, n_a, n_l, c] | [E, c]}``: the pairs' relative features of the groups of ``rel_dims``, dense
        or one row per edge of the mask (in the order of its :class:`FlatEdges`).

        A mask given as :class:`~torchrl_hgat.edges.Edges` (the True entries as ``(world, recv, send)``)
        runs :func:`edge_attention` instead of the dense kernel: same result, no ``[B, n_a, n_l]`` tensor; given as
        :class:`FlatEdges`, its senders are a flat ``[S, D_l]`` list (:func:`observed_senders`).
        Returns ``[B, n_a, H]``, and with ``return_weights`` also ``{l: [B, h, n_a, n_l]}``
        (computed with the hand-written attention; dense masks only).
        """
        queries = self.query(query).chunk(len(self.groups), dim=-1)
        outs, weights = [], {}
        for g, q in zip(self.groups, queries):
            mask = masks[g]
            k, v = self.key_value[g](senders[g]).chunk(2, dim=-1)
            r = None if rel is None else rel.get(g)
            rel_kv = {} if r is None else dict(zip(("rel_key", "rel_value"), self._rel_projections(g)))
            if isinstance(mask, (Edges, FlatEdges)):
                if return_weights:
                    raise ValueError("attention weights need dense masks (model.attention=dense)")
                batch, n_a = q.shape[:-2], q.shape[-2]
                recv, send = mask.flat(n_a, k.shape[-2]) if isinstance(mask, Edges) else mask
                split = (self.heads, -1)
                o = edge_attention(q.reshape(-1, *q.shape[-1:]).unflatten(-1, split),
                                   k.reshape(-1, k.shape[-1]).unflatten(-1, split),
                                   v.reshape(-1, v.shape[-1]).unflatten(-1, split), recv, send, r, **rel_kv,
                                   impl=self.edge_impl)
                outs.append(o.flatten(-2).reshape(*batch, n_a, -1))
                continue
            q, k, v = self._split_heads(q), self._split_heads(k), self._split_heads(v)
            if r is not None:
                o, w = relative_attention(q, k, v, mask, r, **rel_kv)
                if return_weights:
                    weights[g] = w
            elif return_weights:
                w = attention_weights(q, k, mask)
                weights[g] = w
                o = w @ v
            else:
                o = masked_attention(q, k, v, mask, self.attn_impl)
            outs.append(o.transpose(-2, -3).flatten(-2))
        out = self.f_g(torch.cat(outs, dim=-1))
        return (out, weights) if return_weights else out


class GroupEncoders(nn.Module):
    """One encoder ``f_e^l`` (Linear + ReLU) per entity group: ``{g: [B, n_g, d_g]} -> {g: [B, n_g, H]}``."""

    def __init__(self, state_dims: Mapping[str, int], hidden: int = 256) -> None:
        super().__init__()
        self.encoders = nn.ModuleDict(
            {g: nn.Sequential(nn.Linear(d, hidden), nn.ReLU()) for g, d in state_dims.items()}
        )

    def forward(self, states: Mapping[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        return {g: enc(states[g]) for g, enc in self.encoders.items()}


class ObservationHGAT(nn.Module):
    """First HGAT layer: agent ``i`` of group ``a`` attends over the entities it observes.

    ``forward(emb, masks, rel=None)``: ``emb {g: [B, n_g, H]}`` (must hold ``a`` and every obs group),
    ``masks {g: bool [B, n_a, n_g]}`` (``(a, "obs_mask", g)``) -> ``e' [B, n_a, H]``. With ``rel_dims``
    (egocentric frame), ``rel {g: [B, n_a, n_g, c_g] | [E_g, c_g]}`` are the pairs' relative states
    (:class:`HGATLayer`).
    """

    def __init__(
        self, group: str, obs_groups: Sequence[str], hidden: int = 256, heads: int = 4, attn_impl: str = "auto",
        rel_dims: Mapping[str, int] | None = None,
    ) -> None:
        super().__init__()
        self.group = group
        self.layer = HGATLayer(hidden, {g: hidden for g in obs_groups}, hidden, heads, attn_impl, rel_dims)

    def forward(self, emb, masks, return_weights: bool = False, rel=None):
        return self.layer(emb[self.group], emb, masks, return_weights, rel)


class CommunicationHGAT(nn.Module):
    """Second HGAT layer(s): agent ``i`` attends over the messages ``e'_j`` of the agents it hears.

    Communication is within the agent group (docs/contract.md §3). Hop ``k`` maps ``x^{k-1}`` to
    ``x^k = HGAT(query x^{k-1}_i, messages x^{k-1}_j, comm_mask)`` with ``x^0 = e'``; ``e'' = x^{n_hops}``.
    ``forward(e_prime [B, n_a, H], mask bool [B, n_a, n_a], rel=None) -> [B, n_a, H]``. With ``rel_dim`` c
    (egocentric frame), a message also carries the sender's position relative to the receiver,
    ``rel [B, n_a, n_a, c] | [E, c]`` (:class:`HGATLayer`), at every hop.
    """

    def __init__(
        self, group: str, hidden: int = 256, heads: int = 4, n_hops: int = 1, attn_impl: str = "auto",
        rel_dim: int | None = None,
    ) -> None:
        super().__init__()
        if n_hops < 1:
            raise ValueError(f"n_hops must be >= 1, got {n_hops}")
        self.group = group
        self.hops = nn.ModuleList(
            HGATLayer(hidden, {group: hidden}, hidden, heads, attn_impl, rel_dim and {group: rel_dim})
            for _ in range(n_hops)
        )

    def forward(self, e_prime: torch.Tensor, mask: torch.Tensor, return_weights: bool = False, rel=None):
        x, weights = e_prime, []
        rel = None if rel is None else {self.group: rel}
        for layer in self.hops:
            if return_weights:
                x, w = layer(x, {self.group: x}, {self.group: mask}, True, rel)
                weights.append(w[self.group])
            else:
                x = layer(x, {self.group: x}, {self.group: mask}, rel=rel)
        return (x, weights) if return_weights else x


class GRUCell(nn.Module):
    """GRU cell written with two Linear layers, same maths and parameter layout as ``torch.nn.GRUCell``.

    (``nn.GRUCell`` runs in fp32 under CPU autocast; this one runs its matmuls in bf16.)
    ``forward(x [M, D], h [M, H]) -> [M, H]``.
    """

    def __init__(self, input_size: int, hidden_size: int) -> None:
        super().__init__()
        self.ih = nn.Linear(input_size, 3 * hidden_size)
        self.hh = nn.Linear(hidden_size, 3 * hidden_size)
        bound = 1.0 / math.sqrt(hidden_size)
        for p in self.parameters():
            nn.init.uniform_(p, -bound, bound)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        xr, xz, xn = self.ih(x).chunk(3, dim=-1)
        hr, hz, hn = self.hh(h).chunk(3, dim=-1)
        r = torch.sigmoid(xr + hr)
        z = torch.sigmoid(xz + hz)
        n = torch.tanh(xn + r * hn)
        return (1 - z) * n + z * h.to(n.dtype)


class RecurrentUnit(nn.Module):
    """``f_R``: GRU(H) + FC to ``n_out`` (``gru=False``: Linear + ReLU in place of the GRU, no state).

    ``forward(x [M, D], h [M, H] | None) -> (out [M, n_out], h' [M, H] | None)``.
    """

    def __init__(self, input_size: int, hidden: int, n_out: int, gru: bool = True) -> None:
        super().__init__()
        self.gru = gru
        self.cell = GRUCell(input_size, hidden) if gru else nn.Sequential(nn.Linear(input_size, hidden), nn.ReLU())
        self.head = nn.Linear(hidden, n_out)

    def forward(self, x: torch.Tensor, h: torch.Tensor | None = None):
        if self.gru:
            h_next = self.cell(x, h)
            return self.head(h_next), h_next
        return self.head(self.cell(x)), None
