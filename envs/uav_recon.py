"""UAV recon, the cooperative scenario of the paper (Sec. 4.1; rules in docs/contract.md §5).

N UAVs scout n static points of interest (PoIs) in an ``area_size``² square for ``episode_length``
timeslots. Each timeslot, every UAV picks one of 5 accelerations (+x, −x, +y, −y, none):

1. ``v <- v + a``, scaled back to ``|v| <= max_speed``; ``P <- P + v``. A UAV that would leave the area is
   clamped to it, its velocity across that wall set to 0, and it pays ``penalty`` (once per timeslot).
2. PoI j is *covered* when some UAV is at distance ``< recon_range``; ``k_j`` UAVs cover it.
3. Energy ``E_i = hover_energy + |v_i| / max_speed · move_energy``.
4. Reward (eq. 7) ``r_i = (eta1·r_indv + eta2·r_shared) / E_i − p_i`` with ``r_indv`` the number of PoIs
   covered by i alone (−1 when none) and ``r_shared = Σ_{j covered by i, k_j >= 2} 1/k_j``.
5. Masks from the new positions: a UAV observes UAVs and PoIs at distance ``< obs_range`` and hears UAVs at
   distance ``< comm_range`` (itself included).

``masks="none"`` (for thousands of UAVs) emits no masks and finds the covering pairs with a cell list
(:mod:`~torchrl_hgat.envs.neighbours`), so no ``[B, N, n]`` tensor is ever built: the rules are the same and
the networks rebuild the masks' neighbour lists from the states with :class:`UAVNeighbours`, the same rule.

Running metrics over timeslots 1..t (eq. 4–6), with ``c_j`` the timeslots PoI j was covered:
coverage ``Σc_j / (n·t)``, Jain fairness ``(Σc_j)² / (n·Σc_j²)`` (0 when all ``c_j = 0``), energy = mean ``E_i``.
The episode is truncated after ``episode_length`` timeslots.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import torch
from tensordict import TensorDict
from torchrl.data import Composite
from torchrl.envs import EnvBase

from . import _common as C
from .neighbours import Edges, radius_edges

POI_DISTRIBUTIONS = ("uniform", "clustered")
METRICS = ("coverage", "fairness", "energy")
MASK_MODES = ("auto", "dense", "none")
AUTO_DENSE_MAX = 2 ** 18
"""``masks="auto"`` emits dense masks while ``N·(N + n)`` is at most this (benchmarks/scaling.py), none above."""


@dataclass(frozen=True)
class UAVNeighbours:
    """Rule 5 as neighbour lists: ``rule({("uav","state"): [B,N,4], ("poi","state"): [B,n,2]}) -> {mask key: Edges}``.

    The edges are exactly the True entries of the env's dense masks for the same states (same distance rule);
    ``rule(tensors, keys)`` builds only the mask keys ``keys``.
    """

    obs_range: float
    comm_range: float
    in_keys: ClassVar[tuple] = (("uav", "state"), ("poi", "state"))
    mask_keys: ClassVar[tuple] = (("uav", "obs_mask", "uav"), ("uav", "obs_mask", "poi"), ("uav", "comm_mask", "uav"))

    def __call__(self, tensors, keys=None) -> dict[tuple, Edges]:
        uav, poi = tensors[("uav", "state")][..., :2], tensors[("poi", "state")]
        rules = {("uav", "obs_mask", "uav"): lambda: radius_edges(uav, uav, self.obs_range),
                 ("uav", "obs_mask", "poi"): lambda: radius_edges(uav, poi, self.obs_range),
                 ("uav", "comm_mask", "uav"): lambda: radius_edges(uav, uav, self.comm_range)}
        return {k: rule() for k, rule in rules.items() if keys is None or k in keys}


class UAVReconEnv(EnvBase):
    """Vectorised UAV recon over ``num_envs`` independent worlds (``batch_size=[num_envs]``).

    Keys (B worlds, N UAVs, n PoIs): ``("uav","state")`` ``[B,N,4]`` (x, y, vx, vy), ``("poi","state")``
    ``[B,n,2]``, ``("uav","obs_mask","uav")`` ``[B,N,N]``, ``("uav","obs_mask","poi")`` ``[B,N,n]``,
    ``("uav","comm_mask","uav")`` ``[B,N,N]``, ``("metrics", m)`` ``[B,1]``; action ``("uav","action")``
    int64 ``[B,N]``; reward ``("uav","reward")`` ``[B,N,1]``; root ``done/terminated/truncated`` ``[B,1]``.

    ``env.reset(td)`` draws new worlds for those named by ``td["_reset"]`` (all without it) and keeps the
    others. ``env.reset(td, set_state=True)`` (TorchRL's deterministic reset) starts them instead from the
    entity states ``("uav","state")`` / ``("poi","state")`` in ``td``; a group not given is drawn at random.
    """

    _supports_set_state = True  # reset(td, set_state=True) starts from the states in td

    def __init__(self, num_envs: int = 1, n_uavs: int = 20, n_pois: int = 120, area_size: float = 200.0,
                 recon_range: float = 10.0, obs_range: float = 15.0, comm_range: float = 30.0,
                 max_speed: float = 10.0, acc: float = 5.0, hover_energy: float = 0.5,
                 move_energy: float = 0.5, penalty: float = 1.0, eta1: float = 1.0, eta2: float = 0.1,
                 episode_length: int = 100, poi_distribution: str = "uniform", masks: str = "auto",
                 seed: int | None = None, device="cpu"):
        self.num_envs = C.check_int("num_envs", num_envs, 1)
        self.n_uavs = C.check_int("n_uavs", n_uavs, 1)
        self.n_pois = C.check_int("n_pois", n_pois, 1)
        self.episode_length = C.check_int("episode_length", episode_length, 1)
        for name in ("area_size", "recon_range", "obs_range", "comm_range", "max_speed", "acc"):
            setattr(self, name, C.check_positive(name, locals()[name]))
        for name in ("hover_energy", "move_energy", "penalty", "eta1", "eta2"):
            setattr(self, name, C.check_non_negative(name, locals()[name]))
        if hover_energy <= 0:
            raise ValueError(f"hover_energy must be > 0 (a hovering UAV's energy divides its reward), got {hover_energy!r}")
        if poi_distribution not in POI_DISTRIBUTIONS:
            raise ValueError(f"poi_distribution must be one of {POI_DISTRIBUTIONS}, got {poi_distribution!r}")
        self.poi_distribution = poi_distribution
        if masks not in MASK_MODES:
            raise ValueError(f"masks must be one of {MASK_MODES}, got {masks!r}")
        if masks == "auto":
            masks = "dense" if self.n_uavs * (self.n_uavs + self.n_pois) <= AUTO_DENSE_MAX else "none"
        self.masks = masks
        super().__init__(batch_size=torch.Size([self.num_envs]), device=C.check_device(device))
        self._directions = torch.tensor(C.ACTION_DIRECTIONS, device=self.device)
        self._make_specs()
        self._generator = C.make_generator(self.device, seed)
        B, N, n = self.num_envs, self.n_uavs, self.n_pois
        self._uav = torch.zeros(B, N, 4, device=self.device)
        self._poi = torch.zeros(B, n, 2, device=self.device)
        self._t = torch.zeros(B, dtype=torch.long, device=self.device)
        self._visits = torch.zeros(B, n, device=self.device)  # c_j
        self._energy_sum = torch.zeros(B, device=self.device)
        self._covered = torch.zeros(B, n, dtype=torch.bool, device=self.device)

    @property
    def group_map(self) -> dict[str, list[str]]:
        """TorchRL's group map: the agent group ``uav`` and its agents' names."""
        return {"uav": [f"uav_{i}" for i in range(self.n_uavs)]}

    def neighbour_rule(self) -> UAVNeighbours:
        """The mask rule as neighbour lists (what a network reads when ``masks="none"``)."""
        return UAVNeighbours(self.obs_range, self.comm_range)

    def state_scale(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """``{group: (loc, scale)}`` that map each group's state to about [-1, 1] (centre, half side, max speed)."""
        half = self.area_size / 2
        return {"uav": (torch.tensor([half, half, 0.0, 0.0]), torch.tensor([half, half, self.max_speed, self.max_speed])),
                "poi": (torch.tensor([half, half]), torch.tensor([half, half]))}

    def _make_specs(self) -> None:
        B, N, n, dev = self.num_envs, self.n_uavs, self.n_pois, self.device
        masks = {} if self.masks == "none" else dict(
            obs_mask=C.group_spec(B, N, dev, uav=C.mask_spec(B, N, N, dev), poi=C.mask_spec(B, N, n, dev)),
            comm_mask=C.group_spec(B, N, dev, uav=C.mask_spec(B, N, N, dev)))
        self.observation_spec = Composite(
            uav=C.group_spec(B, N, dev, state=C.state_spec(B, N, 4, dev), **masks),
            poi=C.group_spec(B, n, dev, state=C.state_spec(B, n, 2, dev)),
            metrics=C.metrics_spec(B, METRICS, dev),
            shape=(B,), device=dev)
        self.action_spec = Composite(uav=C.group_spec(B, N, dev, action=C.action_spec(B, N, dev)),
                                     shape=(B,), device=dev)
        self.reward_spec = Composite(uav=C.group_spec(B, N, dev, reward=C.reward_spec(B, N, dev)),
                                     shape=(B,), device=dev)
        self.done_spec = C.done_spec(B, dev)

    def _set_seed(self, seed: int | None) -> None:
        self._generator = C.make_generator(self.device, seed)

    # ---------------------------------------------------------------- reset
    def _sample_pois(self, k: int) -> torch.Tensor:
        """``[k, n, 2]`` PoI positions for k new worlds."""
        L, n, g = self.area_size, self.n_pois, self._generator
        if self.poi_distribution == "uniform":
            return torch.rand(k, n, 2, generator=g, device=self.device) * L
        centres = torch.empty(k, 3, 2, device=self.device)
        todo = torch.ones(k, dtype=torch.bool, device=self.device)
        pairs = torch.tensor([[0, 1], [0, 2], [1, 2]], device=self.device)
        while bool(todo.any()):  # rejection sampling, vectorised over the worlds still to place
            m = int(todo.sum())
            cand = (0.15 + 0.7 * torch.rand(m, 3, 2, generator=g, device=self.device)) * L
            gap = (cand[:, pairs[:, 0]] - cand[:, pairs[:, 1]]).norm(dim=-1)
            ok = (gap >= 0.25 * L).all(-1)
            idx = todo.nonzero().squeeze(-1)
            centres[idx[ok]] = cand[ok]
            todo[idx[ok]] = False
        sizes = [n // 3 + (1 if c < n % 3 else 0) for c in range(3)]
        cluster = torch.repeat_interleave(torch.arange(3, device=self.device), torch.tensor(sizes, device=self.device))
        pois = centres[:, cluster] + 0.1 * L * torch.randn(k, n, 2, generator=g, device=self.device)
        return pois.clamp(0.0, L)

    def _reset(self, tensordict=None, set_state: bool = False, **kwargs) -> TensorDict:
        B, N, n, L = self.num_envs, self.n_uavs, self.n_pois, self.area_size
        mask = C.reset_mask(tensordict, self.batch_size, self.device)
        idx = mask.nonzero().squeeze(-1)
        k = idx.numel()
        uav_given = C.given_state(tensordict if set_state else None, ("uav", "state"), (B, N, 4), L)
        poi_given = C.given_state(tensordict if set_state else None, ("poi", "state"), (B, n, 2), L)
        if uav_given is not None:
            self._uav[idx] = uav_given[idx].to(self._uav)
        else:
            pos = torch.rand(k, N, 2, generator=self._generator, device=self.device) * L
            self._uav[idx] = torch.cat([pos, torch.zeros_like(pos)], dim=-1)
        self._poi[idx] = poi_given[idx].to(self._poi) if poi_given is not None else self._sample_pois(k)
        self._t[idx] = 0
        self._visits[idx] = 0.0
        self._energy_sum[idx] = 0.0
        k, _, _, uav_poi = self._coverage()
        self._covered = k > 0
        out = self._observation(uav_poi)
        flag = torch.zeros(B, 1, dtype=torch.bool, device=self.device)
        out.update({"done": flag, "terminated": flag.clone(), "truncated": flag.clone()})
        return out

    # ----------------------------------------------------------------- step
    def _step(self, tensordict) -> TensorDict:
        action = C.check_actions(("uav", "action"), tensordict.get(("uav", "action")))
        self._uav, hit_wall = C.move(self._uav, action, self.acc, self.max_speed, self.area_size, self._directions)
        k, n_indv, r_shared, uav_poi = self._coverage()
        r_indv = torch.where(n_indv > 0, n_indv, torch.full_like(n_indv, -1.0))
        energy = self.hover_energy + self._uav[..., 2:].norm(dim=-1) / self.max_speed * self.move_energy
        reward = (self.eta1 * r_indv + self.eta2 * r_shared) / energy - self.penalty * hit_wall.float()

        self._covered = k > 0
        self._visits += self._covered.float()
        self._energy_sum += energy.mean(-1)
        self._t += 1
        truncated = (self._t >= self.episode_length).unsqueeze(-1)
        out = self._observation(uav_poi)
        out.update({("uav", "reward"): reward.unsqueeze(-1), "done": truncated.clone(),
                    "terminated": torch.zeros_like(truncated), "truncated": truncated})
        return out

    def _coverage(self):
        """Rule 2: ``k`` int ``[B, n]`` UAVs covering each PoI, ``n_indv`` ``[B, N]`` PoIs each UAV covers alone,
        ``r_shared`` ``[B, N]``, and the ``[B, N, n]`` squared distances (None when ``masks="none"``)."""
        B, N, n = self.num_envs, self.n_uavs, self.n_pois
        if self.masks == "dense":
            uav_poi = C.squared_distance(self._uav[..., :2], self._poi)  # [B, N, n]
            covers = uav_poi < self.recon_range ** 2
            k = covers.sum(1, keepdim=True, dtype=torch.int32)  # [B, 1, n]
            n_indv = (covers & (k == 1)).sum(-1, dtype=torch.int32).float()
            r_shared = (covers & (k >= 2)).float().div(k.clamp_min(1)).sum(-1)
            return k.squeeze(1), n_indv, r_shared, uav_poi
        covers = radius_edges(self._uav[..., :2], self._poi, self.recon_range)
        uav, poi = covers.flat(N, n)
        k = torch.zeros(B * n, dtype=torch.int32, device=self.device).index_add_(
            0, poi, torch.ones_like(poi, dtype=torch.int32))
        k_pair = k[poi]
        n_indv = torch.zeros(B * N, device=self.device).index_add_(0, uav, (k_pair == 1).float())
        shared = torch.where(k_pair >= 2, 1.0 / k_pair.clamp_min(1).float(), 0.0)
        r_shared = torch.zeros(B * N, device=self.device).index_add_(0, uav, shared)
        return k.view(B, n), n_indv.view(B, N), r_shared.view(B, N), None

    def _observation(self, uav_poi: torch.Tensor | None) -> TensorDict:
        """States, masks (``masks="dense"``) and running metrics of every world, from ``uav_poi`` ``[B,N,n]``
        squared distances."""
        B, N, n = self.num_envs, self.n_uavs, self.n_pois
        t = self._t.clamp_min(1).float()
        total = self._visits.sum(-1)
        square = self._visits.square().sum(-1)
        fairness = torch.where(square > 0, total.square() / (n * square.clamp_min(1e-12)), torch.zeros_like(total))
        uav = TensorDict({"state": self._uav.clone()}, batch_size=(B, N))
        if self.masks == "dense":
            uav_uav = C.squared_distance(self._uav[..., :2], self._uav[..., :2])
            uav["obs_mask"] = TensorDict({"uav": uav_uav < self.obs_range ** 2, "poi": uav_poi < self.obs_range ** 2},
                                         batch_size=(B, N))
            uav["comm_mask"] = TensorDict({"uav": uav_uav < self.comm_range ** 2}, batch_size=(B, N))
        return TensorDict({
            "uav": uav,
            "poi": TensorDict({"state": self._poi.clone()}, batch_size=(B, n)),
            "metrics": TensorDict({"coverage": (total / (n * t)).unsqueeze(-1),
                                   "fairness": fairness.unsqueeze(-1),
                                   "energy": (self._energy_sum / t).unsqueeze(-1)}, batch_size=(B,)),
        }, batch_size=(B,), device=self.device)

    # --------------------------------------------------------------- render
    def render_legend(self, width: int = 480):
        """RGB array ``[h, width, 3]`` uint8 naming the marks of :meth:`render`'s frames."""
        from .render import UAV_RECON_LEGEND, legend_strip

        return legend_strip(UAV_RECON_LEGEND, width)

    def render(self, world: int = 0):
        """RGB array ``[H, W, 3]`` uint8 of one world (world 0 by default)."""
        from .render import render_uav_recon

        return render_uav_recon(self._uav[world, :, :2].cpu().numpy(), self._poi[world].cpu().numpy(),
                                self._covered[world].cpu().numpy(), self.area_size, self.recon_range,
                                self.comm_range, title=f"t = {int(self._t[world])}")
