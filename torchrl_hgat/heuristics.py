"""Hand-written policies to compare learned ones with, as TensorDictModules.

They read only the layout keys of docs/contract.md §2 and write ``(a, "action")`` int64 ``[B, n_a]``,
vectorised over worlds and agents. Actions are the accelerations ``acc·ACTION_DIRECTIONS[k]``:
``0:(+acc,0) 1:(-acc,0) 2:(0,+acc) 3:(0,-acc) 4:(0,0)``; each controller forms a desired
velocity per agent and picks the action whose next velocity (``v + a·dt``, scaled back to
``max_speed``) lands closest to it, so "brake" and "hover" fall out of the same rule.

:data:`FIXED_POLICIES` are those that ``training.fixed_groups`` can give a group instead of a learned policy
(:class:`FixedGroups`, parsed by :func:`fixed_groups`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential

from .config import ConfigError
from .envs import ACTION_DIRECTIONS, squared_distance
from .envs.neighbours import radius_edges

__all__ = [
    "RandomPolicy",
    "GreedyCoveragePolicy",
    "TeamMemoryGreedyPolicy",
    "ChaseNearestPredator",
    "FleeNearestPrey",
    "FleeNearestAdversary",
    "FixedPolicy",
    "FIXED_POLICIES",
    "FixedGroups",
    "fixed_groups",
    "baseline_policy",
    "choose_action",
]

_EPS = 1e-6


def choose_action(vel: torch.Tensor, desired: torch.Tensor, acc: float, max_speed: float, dt: float = 1.0) -> torch.Tensor:
    """Index of the action whose next velocity is closest to ``desired``.

    vel, desired: ``[..., 2]``; returns int64 ``[...]`` in 0..4 (ties go to the lower index).
    """
    table = vel.new_tensor(ACTION_DIRECTIONS) * (acc * dt)               # [5, 2]
    nxt = vel.unsqueeze(-2) + table                                      # [..., 5, 2]
    speed = nxt.norm(dim=-1, keepdim=True)
    nxt = nxt * torch.clamp(max_speed / speed.clamp_min(_EPS), max=1.0)
    return (nxt - desired.unsqueeze(-2)).square().sum(-1).argmin(-1)


def _unit(x: torch.Tensor) -> torch.Tensor:
    """``x / |x|`` over the last dim, 0 where ``x`` is 0."""
    n = x.norm(dim=-1, keepdim=True)
    return torch.where(n > _EPS, x / n.clamp_min(_EPS), torch.zeros_like(x))


def _cap(x: torch.Tensor, max_norm: float) -> torch.Tensor:
    """``x`` scaled back to norm ≤ ``max_norm`` over the last dim."""
    n = x.norm(dim=-1, keepdim=True)
    return x * torch.clamp(max_norm / n.clamp_min(_EPS), max=1.0)


def _wall_push(pos: torch.Tensor, area_size: float, margin: float) -> torch.Tensor:
    """``[..., 2]`` push away from walls, growing linearly from 0 at ``margin`` to 1 at the wall."""
    low = torch.clamp((margin - pos) / margin, min=0.0)
    high = torch.clamp((pos - (area_size - margin)) / margin, min=0.0)
    return low - high


def nearest_in_range(pos: torch.Tensor, other: torch.Tensor, radius: float, live: torch.Tensor | None = None,
                     live_other: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """For each entity at ``pos [B, n, 2]``: the index ``[B, n]`` of the nearest entity at ``other [B, m, 2]``
    closer than ``radius`` (the first on a tie, as ``argmin``; 0 where none), and whether there is one ``[B, n]``.

    ``live`` bool ``[B, n]`` and ``live_other`` ``[B, m]`` (None: all alive) exclude dead entities at either end. The
    envs' rule for worlds without masks, from :func:`~torchrl_hgat.envs.neighbours.radius_edges`: no ``[B, n, m]``
    distance matrix.
    """
    B, n, m = pos.shape[0], pos.shape[-2], other.shape[-2]
    edges = radius_edges(pos, other, radius)
    recv, send = edges.world * n + edges.recv, edges.world * m + edges.send
    keep = torch.ones_like(recv, dtype=torch.bool)
    if live is not None:
        keep &= live.reshape(-1)[recv]
    if live_other is not None:
        keep &= live_other.reshape(-1)[send]
    recv, send, local = recv[keep], send[keep], edges.send[keep]
    d = squared_distance(pos.reshape(-1, 1, 2)[recv], other.reshape(-1, 1, 2)[send]).reshape(-1)
    best = d.new_full((B * n,), float("inf")).scatter_reduce(0, recv, d, "amin")
    first = local.masked_fill(d != best[recv], m)  # the smallest index among the nearest
    index = torch.full((B * n,), m, dtype=torch.long, device=pos.device).scatter_reduce(0, recv, first, "amin")
    seen = index < m
    return index.masked_fill(~seen, 0).reshape(B, n), seen.reshape(B, n)


class RandomPolicy(TensorDictModuleBase):
    """Uniform actions for agent group ``group``: reads ``(group, "state")`` ``[B, n, d]``,
    writes ``(group, "action")`` int64 ``[B, n]`` in ``0..n_actions-1``.

    ``generator`` (a ``torch.Generator`` on the state's device) makes the draws reproducible.
    """

    def __init__(self, group: str, n_actions: int = 5, generator: torch.Generator | None = None):
        super().__init__()
        if n_actions < 1:
            raise ValueError(f"n_actions must be >= 1, got {n_actions}")
        self.group, self.n_actions, self.generator = group, int(n_actions), generator
        self.in_keys = [(group, "state")]
        self.out_keys = [(group, "action")]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        state = tensordict.get((self.group, "state"))
        action = torch.randint(0, self.n_actions, state.shape[:-1], generator=self.generator,
                               device=state.device)
        tensordict.set((self.group, "action"), action)
        return tensordict


class GreedyCoveragePolicy(TensorDictModuleBase):
    """Greedy coverage controller for UAV recon.

    Reads ``(uav, "state")`` ``[B, N, 4]``, ``(poi, "state")`` ``[B, n, 2]``,
    ``(uav, "obs_mask", poi)`` ``[B, N, n]`` and ``(uav, "comm_mask", uav)`` ``[B, N, N]``, or, where the env emits
    no masks (``env.masks=none``), the same rule from the states (``obs_range``, ``comm_range``) as neighbour lists;
    writes ``(uav, "action")`` ``[B, N]``.

    A PoI is *claimed* by a neighbour (a UAV it hears, not itself) that covers it and is closer
    to it than the UAV is. Each UAV heads for the centroid of the observed unclaimed PoIs,
    slowing down as it gets there (desired velocity ``gain·(centroid − x)``), so it stops over
    them; it is pushed apart from neighbours closer than ``2·recon_range`` and off the walls.
    With nothing to cover it explores: it keeps its heading at full speed (initially away from
    its neighbours, else toward the area centre), turning back at the walls.
    Memory: ``O(B·N²·n)`` for the claims with the dense masks; with none, ``O(edges)`` (the claims are joined
    over the communication and cover edges), so it runs at thousands of UAVs.
    """

    def __init__(
        self,
        recon_range: float = 10.0,
        area_size: float = 200.0,
        max_speed: float = 10.0,
        acc: float = 5.0,
        gain: float = 1.0,
        repulsion: float = 0.5,
        dt: float = 1.0,
        group: str = "uav",
        target_group: str = "poi",
        obs_range: float = 15.0,
        comm_range: float = 30.0,
    ):
        super().__init__()
        self.recon_range, self.area_size, self.max_speed, self.acc = recon_range, area_size, max_speed, acc
        self.obs_range, self.comm_range = obs_range, comm_range
        self.gain, self.repulsion, self.dt = gain, repulsion, dt
        self.group, self.target_group = group, target_group
        self.in_keys = [(group, "state"), (target_group, "state"),
                        (group, "obs_mask", target_group), (group, "comm_mask", group)]
        self.out_keys = [(group, "action")]

    def _dense_terms(self, pos, poi, sees, hears):
        """From the dense masks (``sees [B, N, n]``, ``hears [B, N, N]`` without self): the centroid of each UAV's
        observed unclaimed PoIs ``[B, N, 2]``, whether it has one ``[B, N, 1]``, the push from neighbours closer than
        2R ``[B, N, 2]``, the sum of the offsets from its neighbours ``[B, N, 2]`` and ``covers [B, N, n]``."""
        d = squared_distance(pos, poi)                                      # [B, N, n]
        covers = d < self.recon_range ** 2
        # claimed[b,i,k]: some neighbour j of i covers k and is closer to it than i
        closer = covers.unsqueeze(-3) & (d.unsqueeze(-3) < d.unsqueeze(-2))  # [B, i, j, n]
        claimed = (closer & hears.unsqueeze(-1)).any(-2)                    # [B, N, n]
        free = (sees & ~claimed).to(pos.dtype)
        count = free.sum(-1, keepdim=True)                                  # [B, N, 1]
        centroid = (free @ poi) / count.clamp_min(1.0)

        # spread from neighbours closer than 2R
        diff = pos.unsqueeze(-2) - pos.unsqueeze(-3)                        # [B, i, j, 2]
        dist = diff.norm(dim=-1, keepdim=True)
        crowd = hears.unsqueeze(-1) & (dist < 2 * self.recon_range)
        weight = torch.clamp(1.0 - dist / (2 * self.recon_range), min=0.0)
        push = (torch.where(crowd, _unit(diff) * weight, 0.0)).sum(-2)      # [B, N, 2]
        offsets = torch.where(hears.unsqueeze(-1), diff, 0.0).sum(-2)
        return centroid, count > 0, push, offsets, covers

    def _sparse_terms(self, pos, poi):
        """:meth:`_dense_terms`' first four from neighbour lists of the states (the env's rule: ``obs_range``,
        ``comm_range``; ``covers``: ``recon_range``), ``pos [B, N, 2]``, ``poi [B, n, 2]``: the claims are the
        triples (i, j, k) of a communication edge (i, j) and a cover edge (j, k), joined on j."""
        B, N, n = pos.shape[0], pos.shape[1], poi.shape[1]
        device, R = pos.device, self.recon_range
        obs = radius_edges(pos, poi, self.obs_range)                        # (world, i, k): i observes k
        cover = radius_edges(pos, poi, R)                                   # (world, j, k), sorted by world, j
        comm = radius_edges(pos, pos, self.comm_range)
        comm = comm.keep(comm.recv != comm.send)                            # (world, i, j): i hears j
        counts = torch.bincount(cover.world * N + cover.recv, minlength=B * N)
        starts = counts.cumsum(0) - counts
        row = comm.world * N + comm.send
        degree = counts[row]                                                # cover edges of each edge's j
        edge = torch.repeat_interleave(torch.arange(len(comm), device=device), degree)
        within = torch.arange(int(degree.sum()), device=device) - torch.repeat_interleave(degree.cumsum(0) - degree,
                                                                                          degree)
        k = cover.send[torch.repeat_interleave(starts[row], degree) + within]
        w, i, j = comm.world[edge], comm.recv[edge], comm.send[edge]
        target = poi[w, k].unsqueeze(-2)                                    # [T, 1, 2]
        claim = (squared_distance(pos[w, j].unsqueeze(-2), target) < squared_distance(pos[w, i].unsqueeze(-2), target))
        claim = claim.view(-1)
        obs_key, order = ((obs.world * N + obs.recv) * n + obs.send).sort()
        claim_key = ((w * N + i) * n + k)[claim]
        claimed = torch.zeros(len(obs), dtype=torch.bool, device=device)
        if len(obs) and claim_key.numel():
            at = torch.searchsorted(obs_key, claim_key).clamp_max(len(obs) - 1)
            claimed[order[at[obs_key[at] == claim_key]]] = True
        free = ~claimed
        rows = (obs.world * N + obs.recv)[free]
        count = torch.zeros(B * N, 1, dtype=pos.dtype, device=device).index_add_(
            0, rows, torch.ones(rows.numel(), 1, dtype=pos.dtype, device=device))
        total = torch.zeros(B * N, 2, dtype=pos.dtype, device=device).index_add_(
            0, rows, poi[obs.world[free], obs.send[free]])
        centroid = (total / count.clamp_min(1.0)).view(B, N, 2)

        diff = pos[comm.world, comm.recv] - pos[comm.world, comm.send]      # [E, 2]
        dist = diff.norm(dim=-1, keepdim=True)
        weight = torch.clamp(1.0 - dist / (2 * R), min=0.0)
        near = torch.where(dist < 2 * R, _unit(diff) * weight, 0.0)
        recv = comm.world * N + comm.recv
        push = torch.zeros(B * N, 2, dtype=pos.dtype, device=device).index_add_(0, recv, near).view(B, N, 2)
        offsets = torch.zeros(B * N, 2, dtype=pos.dtype, device=device).index_add_(0, recv, diff).view(B, N, 2)
        return centroid, (count > 0).view(B, N, 1), push, offsets

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        g, t = self.group, self.target_group
        state = tensordict.get((g, "state"))
        pos, vel = state[..., :2], state[..., 2:4]                          # [*, N, 2]
        poi = tensordict.get((t, "state"))[..., :2]                         # [*, n, 2]
        if (g, "obs_mask", t) in tensordict.keys(True):
            sees = tensordict.get((g, "obs_mask", t))                       # [*, N, n]
            eye = torch.eye(pos.shape[-2], dtype=torch.bool, device=pos.device)
            hears = tensordict.get((g, "comm_mask", g)) & ~eye              # [*, N, N]
            centroid, has_target, push, offsets, covers = self._dense_terms(pos, poi, sees, hears)
        else:  # no masks: the same rule as neighbour lists
            lead = pos.shape[:-2]
            terms = self._sparse_terms(pos.reshape(-1, *pos.shape[-2:]), poi.reshape(-1, *poi.shape[-2:]))
            centroid, has_target, push, offsets = (x.reshape(*lead, *x.shape[-2:]) for x in terms)
            sees = covers = None
        walls = _wall_push(pos, self.area_size, self.recon_range)

        seek = _cap(self.gain * (centroid - pos), self.max_speed)
        heading = _unit(vel)
        still = (heading == 0).all(-1, keepdim=True)
        away = _unit(offsets)
        start = torch.where((away == 0).all(-1, keepdim=True),
                            _unit(self.area_size / 2 - pos), away)
        heading = torch.where(still, start, heading)
        # turn back at the walls: never head into a wall closer than R
        margin = self.recon_range
        heading = torch.where((pos < margin) & (heading < 0), -heading, heading)
        heading = torch.where((pos > self.area_size - margin) & (heading > 0), -heading, heading)
        explore = self.max_speed * _unit(heading)

        desired = torch.where(has_target, seek, explore)
        remembered = self.remembered_target(pos, poi, sees, covers)
        if remembered is not None:  # no observed PoI to cover: fly to a remembered one instead of exploring
            target, has_memory = remembered
            desired = torch.where(has_target, seek,
                                  torch.where(has_memory, _cap(self.gain * (target - pos), self.max_speed), explore))
        desired = desired + self.max_speed * self.repulsion * (push + walls)
        action = choose_action(vel, _cap(desired, self.max_speed), self.acc, self.max_speed, self.dt)
        tensordict.set((g, "action"), action)
        return tensordict


    def remembered_target(self, pos, poi, sees, covers):
        """Where a UAV with nothing observed to cover flies instead of exploring: None (no memory) here. ``sees``
        and ``covers`` are the dense ``[B, N, n]`` masks, None where the env emits none."""
        return None


class TeamMemoryGreedyPolicy(GreedyCoveragePolicy):
    """The greedy coverage controller with a team memory of the PoIs seen so far in the episode: the partial-
    observation reference (what a policy that carries every observation in its memory and shares it with the
    whole team could do with the greedy rule).

    Memory ``seen [B, n]``: every PoI some UAV of the world has observed since the episode began (a world whose PoI
    states change has started a new episode and forgets). A UAV that observes no unclaimed PoI flies to the
    nearest remembered PoI that no UAV covers now, and explores as the greedy controller only when there is none.
    Stateful: one instance per rollout of fixed ``B``.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._seen = self._poi = None

    def remembered_target(self, pos, poi, sees, covers):
        if sees is None:
            raise ValueError("the team-memory greedy heuristic reads the dense masks: run the env with "
                             "masks='dense' (env.masks=dense)")
        if self._poi is None or self._poi.shape != poi.shape:
            self._seen = torch.zeros(poi.shape[:-1], dtype=torch.bool, device=poi.device)
        else:  # a new episode in a world: its PoIs moved
            self._seen = self._seen & (self._poi == poi).all(-1).all(-1, keepdim=True)
        self._poi = poi.clone()
        self._seen = self._seen | sees.any(-2)                              # [B, n]
        open_ = self._seen & ~covers.any(-2)                                # remembered, covered by nobody
        d = squared_distance(pos, poi).masked_fill(~open_.unsqueeze(-2), float("inf"))  # [B, N, n]
        nearest = d.argmin(-1)                                              # [B, N]
        target = poi.gather(-2, nearest.unsqueeze(-1).expand(*nearest.shape, 2))
        return target, open_.any(-1, keepdim=True).unsqueeze(-1).expand(*nearest.shape, 1)


class ChaseNearestPredator(TensorDictModuleBase):
    """Predators accelerate toward the nearest observed live prey.

    Reads ``(predator, "state")`` ``[B, Np, 4]``, ``(prey, "state")`` ``[B, Nq, 4]`` and
    ``(predator, "obs_mask", prey)`` ``[B, Np, Nq]`` (which already excludes dead prey), or, where the env emits
    no masks (``env.masks=none``), the same rule from the states: live prey (``(prey, "alive")`` ``[B, Nq]``)
    closer than ``obs_range``; writes ``(predator, "action")`` ``[B, Np]``. The aim leads the prey by ``lead`` timeslots of its
    velocity. A predator that sees no prey wanders: it keeps its heading at full speed (toward
    the area centre when still) and turns back at the walls.
    """

    def __init__(self, max_speed: float = 10.0, acc: float = 5.0, area_size: float = 100.0,
                 lead: float = 1.0, dt: float = 1.0, group: str = "predator", target_group: str = "prey",
                 obs_range: float = 30.0):
        super().__init__()
        self.max_speed, self.acc, self.area_size, self.lead, self.dt = max_speed, acc, area_size, lead, dt
        self.group, self.target_group, self.obs_range = group, target_group, obs_range
        self.in_keys = [(group, "state"), (target_group, "state"), (target_group, "alive")]  # and the mask if any
        self.out_keys = [(group, "action")]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        g, t = self.group, self.target_group
        state = tensordict.get((g, "state"))
        pos, vel = state[..., :2], state[..., 2:4]                          # [B, Np, 2]
        prey = tensordict.get((t, "state"))
        aim = prey[..., :2] + self.lead * self.dt * prey[..., 2:4]          # [B, Nq, 2]
        mask = tensordict.get((g, "obs_mask", t), None)
        if mask is None:  # the env's rule (masks="none"), from neighbour lists
            nearest, sees = nearest_in_range(pos, prey[..., :2], self.obs_range,
                                             live_other=tensordict.get((t, "alive")))
        else:
            d = squared_distance(pos, prey[..., :2]).masked_fill(~mask, float("inf"))  # [B, Np, Nq]
            nearest, sees = d.argmin(-1), mask.any(-1)                              # [B, Np]
        target = torch.gather(aim, -2, nearest.unsqueeze(-1).expand(*nearest.shape, 2))
        chase = self.max_speed * _unit(target - pos)

        heading = _unit(vel)
        still = (heading == 0).all(-1, keepdim=True)
        heading = torch.where(still, _unit(self.area_size / 2 - pos), heading)
        margin = 0.1 * self.area_size
        heading = torch.where((pos < margin) & (heading < 0), -heading, heading)
        heading = torch.where((pos > self.area_size - margin) & (heading > 0), -heading, heading)
        wander = self.max_speed * _unit(heading)

        desired = torch.where(sees.unsqueeze(-1), chase, wander)
        tensordict.set((g, "action"), choose_action(vel, desired, self.acc, self.max_speed, self.dt))
        return tensordict


class FleeNearestPrey(TensorDictModuleBase):
    """Prey accelerate away from the nearest observed predator, staying off the walls.

    Reads ``(prey, "state")`` ``[B, Nq, 4]``, ``(predator, "state")`` ``[B, Np, 4]`` and
    ``(prey, "obs_mask", predator)`` ``[B, Nq, Np]`` (or, without masks, predators closer than ``obs_range`` for
    a live prey, ``(prey, "alive")`` ``[B, Nq]``); writes ``(prey, "action")`` ``[B, Nq]``.
    Desired velocity: full speed away from the nearest seen predator (within
    ``wall_margin·area_size`` of a wall, the part into the wall is dropped so it slides along;
    fleeing straight into a wall it turns 90° toward the centre) plus a wall push that grows
    from 0 at that margin to ``max_speed`` at the wall; a prey that sees no predator only keeps
    off the walls and otherwise brakes. Dead prey get actions too (ignored
    by the env).
    """

    def __init__(self, max_speed: float = 12.0, acc: float = 6.0, area_size: float = 100.0,
                 wall_margin: float = 0.15, dt: float = 1.0, group: str = "prey", threat_group: str = "predator",
                 obs_range: float = 30.0):
        super().__init__()
        self.max_speed, self.acc, self.area_size, self.dt = max_speed, acc, area_size, dt
        self.wall_margin, self.obs_range = wall_margin, obs_range
        self.group, self.threat_group = group, threat_group
        self.in_keys = [(group, "state"), (threat_group, "state"), (group, "alive")]  # and the mask if any
        self.out_keys = [(group, "action")]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        g, t = self.group, self.threat_group
        state = tensordict.get((g, "state"))
        pos, vel = state[..., :2], state[..., 2:4]                          # [B, Nq, 2]
        threat = tensordict.get((t, "state"))[..., :2]                      # [B, Np, 2]
        mask = tensordict.get((g, "obs_mask", t), None)
        if mask is None:  # the env's rule (masks="none"), from neighbour lists
            nearest, sees = nearest_in_range(pos, threat, self.obs_range, tensordict.get((g, "alive")))
        else:
            d = squared_distance(pos, threat).masked_fill(~mask, float("inf"))  # [B, Nq, Np]
            nearest, sees = d.argmin(-1), mask.any(-1)                      # [B, Nq]
        danger = torch.gather(threat, -2, nearest.unsqueeze(-1).expand(*nearest.shape, 2))
        away = _unit(pos - danger)
        # slide along a wall instead of running into it; turn 90° (toward the centre) if blocked
        margin = self.wall_margin * self.area_size
        blocked = ((pos < margin) & (away < 0)) | ((pos > self.area_size - margin) & (away > 0))
        slide = torch.where(blocked, 0.0, away)
        turn = torch.stack((-away[..., 1], away[..., 0]), -1)
        turn = torch.where(((self.area_size / 2 - pos) * turn).sum(-1, keepdim=True) < 0, -turn, turn)
        slide = torch.where((slide == 0).all(-1, keepdim=True), turn, slide)
        flee = torch.where(sees.unsqueeze(-1), self.max_speed * _unit(slide),
                           torch.zeros_like(pos))
        walls = self.max_speed * _wall_push(pos, self.area_size, margin)
        desired = _cap(flee + walls, self.max_speed)
        tensordict.set((g, "action"), choose_action(vel, desired, self.acc, self.max_speed, self.dt))
        return tensordict


class FleeNearestAdversary(TensorDictModuleBase):
    """The good agents' fixed policy in VMAS simple_tag: each picks, of the 4 moves (+x, -x, +y, -y), the one
    closest in direction to ``away from its nearest adversary + wall push`` (the push grows linearly from 0 at
    ``margin`` of the bound to 2 at the bound, pointing inwards; ``bound`` 1 is VMAS simple_tag's default, which
    VmasConfig keeps). Deterministic; landmarks are ignored. Reads ``(group, "state")`` ``[B, n, 4]`` and
    ``(threat_group, "state")`` ``[B, m, 4]`` (x, y, vx, vy), writes ``(group, "action")`` int64 ``[B, n]``."""

    def __init__(self, group: str = "agent", threat_group: str = "adversary", bound: float = 1.0,
                 margin: float = 0.8):
        super().__init__()
        self.group, self.threat_group, self.bound, self.margin = group, threat_group, float(bound), float(margin)
        self.in_keys = [(group, "state"), (threat_group, "state")]
        self.out_keys = [(group, "action")]
        self.register_buffer("directions", torch.tensor([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        me = tensordict.get((self.group, "state"))[..., :2]  # [*, n, 2]
        threat = tensordict.get((self.threat_group, "state"))[..., :2]  # [*, m, 2]
        diff = me.unsqueeze(-2) - threat.unsqueeze(-3)  # [*, n, m, 2]
        nearest = diff.square().sum(-1).argmin(-1, keepdim=True)  # [*, n, 1]
        away = torch.take_along_dim(diff, nearest.unsqueeze(-1), dim=-2).squeeze(-2)
        away = away / away.norm(dim=-1, keepdim=True).clamp_min(1e-6)
        edge = self.margin * self.bound
        push = -torch.sign(me) * ((me.abs() - edge).clamp_min(0) / max(self.bound - edge, 1e-6)) * 2.0
        desired = away + push
        action = (desired @ self.directions.to(desired).T).argmax(-1)
        tensordict.set((self.group, "action"), action)
        return tensordict


# ------------------------------------------------------------------------ training.fixed_groups policies
@dataclass(frozen=True)
class FixedPolicy:
    """A policy ``training.fixed_groups`` can give a group: it plays ``group`` of ``env=ENV``; ``make(env_cfg)``
    builds it, a TensorDictModule writing ``(group, "action")``."""

    env: str
    group: str
    make: Callable[[object], TensorDictModuleBase]


def predator_prey_heuristic(group: str, env_cfg) -> TensorDictModuleBase:
    """The built-in policy of predator–prey ``group`` (``"predator"``: :class:`ChaseNearestPredator`, ``"prey"``:
    :class:`FleeNearestPrey`) for the world of ``env_cfg``: its max speed, the env's acceleration (half of it),
    area and observation range."""
    cls, speed = {"predator": (ChaseNearestPredator, env_cfg.predator_max_speed),
                  "prey": (FleeNearestPrey, env_cfg.prey_max_speed)}[group]
    return cls(max_speed=speed, acc=speed / 2, area_size=env_cfg.area_size, obs_range=env_cfg.obs_range)


#: ``training.fixed_groups`` policy name -> :class:`FixedPolicy`
FIXED_POLICIES: dict[str, FixedPolicy] = {
    "flee_nearest_adversary": FixedPolicy("vmas", "agent", lambda env_cfg: FleeNearestAdversary()),
    "chase_nearest_prey": FixedPolicy("predator_prey", "predator",
                                      lambda env_cfg: predator_prey_heuristic("predator", env_cfg)),
    "flee_nearest_predator": FixedPolicy("predator_prey", "prey",
                                         lambda env_cfg: predator_prey_heuristic("prey", env_cfg)),
}


@dataclass(frozen=True)
class FixedGroups:
    """``training.fixed_groups`` parsed: ``policies`` maps each fixed group to the name of its
    :data:`FIXED_POLICIES` entry (empty: every group learns). Built by :func:`fixed_groups`."""

    policies: tuple[tuple[str, str], ...] = ()

    @classmethod
    def parse(cls, text: str) -> FixedGroups:
        """``"GROUP=POLICY[,GROUP=POLICY]"`` (``""``: none); :class:`ConfigError` naming ``training.fixed_groups``
        and the allowed form and policies for a malformed item, or naming a group given twice."""
        out: dict[str, str] = {}
        for item in filter(None, (part.strip() for part in text.split(","))):
            group, sep, name = (x.strip() for x in item.partition("="))
            if not (sep and group and name):
                raise ConfigError(f"training.fixed_groups must be GROUP=POLICY[,GROUP=POLICY] (policies: "
                                  f"{', '.join(FIXED_POLICIES)}), got {item!r}")
            if group in out:
                raise ConfigError(f"training.fixed_groups names group {group!r} twice")
            out[group] = name
        return cls(tuple(out.items()))

    def __bool__(self) -> bool:
        return bool(self.policies)

    def __contains__(self, group: str) -> bool:
        return any(g == group for g, _ in self.policies)

    def check(self, env_cfg, env) -> None:
        """Raise :class:`ConfigError` (one line naming the group or policy and the allowed values) unless every
        fixed group is an agent group of ``env`` (the base env of ``env_cfg``) given a registered policy of that
        group and env whose inputs the env emits, and some group still learns."""
        groups = list(env.group_map)
        keys = set(env.full_observation_spec.keys(True, True))
        for group, name in self.policies:
            if group not in groups:
                raise ConfigError(f"training.fixed_groups: {group!r} is no agent group of env={env_cfg.name}; its "
                                  f"groups: {', '.join(groups)}")
            fits = [n for n, p in FIXED_POLICIES.items() if (p.env, p.group) == (env_cfg.name, group)]
            if name not in fits:
                raise ConfigError(f"training.fixed_groups: {group}={name}: the fixed policies of group {group!r} of "
                                  f"env={env_cfg.name} are {', '.join(fits) or 'none'} (registered: "
                                  f"{', '.join(FIXED_POLICIES)})")
            missing = [k for k in FIXED_POLICIES[name].make(env_cfg).in_keys if k not in keys]
            if missing:
                raise ConfigError(f"training.fixed_groups: {group}={name} reads {missing}, which this env does not emit")
        if self.policies and all(g in self for g in groups):
            raise ConfigError(f"training.fixed_groups fixes every group ({', '.join(groups)}): at least one must learn")

    def make(self, env_cfg) -> list[TensorDictModuleBase]:
        """The fixed groups' policies (checked by :meth:`check`) for the world of ``env_cfg``, one per group."""
        return [FIXED_POLICIES[name].make(env_cfg) for _, name in self.policies]


@functools.lru_cache(maxsize=None)
def _parse_fixed_groups(text: str) -> FixedGroups:
    return FixedGroups.parse(text)


def fixed_groups(cfg) -> FixedGroups:
    """``cfg.training.fixed_groups`` as a :class:`FixedGroups` (each text parsed once)."""
    return _parse_fixed_groups(cfg.training.fixed_groups)


def baseline_policy(name: str, env, cfg) -> TensorDictModuleBase:
    """The policy of ``torchrl-hgat evaluate --baseline name`` (``random``, ``greedy``, ``greedy_memory``) in ``env``
    (the env of ``cfg``, transformed or not). ``random``: every group not in ``cfg.training.fixed_groups`` draws uniform actions (a generator seeded 0 on the
    env's device), the fixed groups their policies; ``greedy`` / ``greedy_memory``: UAV recon's heuristics."""
    base = getattr(env, "base_env", env)
    if name == "random":
        generator = torch.Generator(device=base.device).manual_seed(0)
        fixed = fixed_groups(cfg)
        drawn = [RandomPolicy(g, int(base.full_action_spec[g, "action"].space.n), generator=generator)
                 for g in base.group_map if g not in fixed]
        return TensorDictSequential(*drawn, *fixed.make(cfg.env))
    if name not in ("greedy", "greedy_memory"):
        raise ConfigError(f"baseline must be one of random, greedy, greedy_memory, got {name!r}")
    greedy = TeamMemoryGreedyPolicy if name == "greedy_memory" else GreedyCoveragePolicy
    return greedy(recon_range=base.recon_range, area_size=base.area_size, max_speed=base.max_speed, acc=base.acc,
                  obs_range=base.obs_range, comm_range=base.comm_range)
