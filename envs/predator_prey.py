"""Predator–prey, the competitive scenario of the paper (Sec. 4.2; rules in docs/contract.md §6).

Predators chase faster prey in an ``area_size``² square for ``episode_length`` timeslots. Each timeslot:

1. Both groups move with the 5 accelerations of UAV recon, ``acc = max_speed / 2`` of their group,
   speeds scaled back to their ``max_speed``, positions clamped to the area (velocity across the wall set
   to 0, no penalty). An eliminated prey's actions are ignored: its position is frozen, its velocity 0.
2. A live prey within ``attack_range`` (strict ``<``) of a predator is eliminated: +10 to each predator
   within range of it, −10 to the prey. It is then out of every mask (row and column).
3. When the last prey falls at timeslot t, the episode terminates, the score is ``S = (T − t) / T``
   (eq. 8) and each predator gets ``10·S`` more. If some prey survives to T, the episode is truncated and
   ``S = 0``. ``("metrics","score")`` is 0 until the episode terminates; ``("metrics","caught")`` is the fraction
   of the world's prey eliminated so far (at the episode's end: how many of them fell, whether or not all did).

Masks: a predator observes live prey at distance ``< obs_range`` and itself; it hears predators at
distance ``< comm_range``. A live prey observes predators at distance ``< obs_range`` and itself; it hears
live prey at distance ``< comm_range``.

``search_shaping = c > 0`` (default 0: the paper's rewards) adds potential-based shaping (Ng et al., 1999) to each
predator's reward, ``c·(γ·Φ(s') − Φ(s))`` with ``γ = shaping_gamma`` and ``Φ = −(distance to the nearest live
prey) / obs_range`` (0 once no prey is alive), read from the full state: a predator that sees no prey is paid for
closing on one, which the game's rewards never do. With ``γ`` the learner's discount, the optimal policies are
those of the unshaped game.

``masks="none"`` (for thousands of agents) emits no masks and finds the attacks with a cell list
(:mod:`~torchrl_hgat.envs.neighbours`), so no ``[B, P, Q]`` tensor is built: the rules are the same, and the networks
rebuild the masks' neighbour lists from the states and ``("prey","alive")`` with :meth:`PredatorPreyEnv.neighbour_rule`.
"""
from __future__ import annotations

import torch
from tensordict import TensorDict
from torchrl.data import Binary, Composite
from torchrl.envs import EnvBase

from . import _common as C
from .neighbours import RangeNeighbours, radius_edges, resolve_masks

ELIMINATION_REWARD = 10.0
METRICS = ("score", "caught")


class PredatorPreyEnv(EnvBase):
    """Vectorised predator–prey over ``num_envs`` worlds (``batch_size=[num_envs]``).

    Keys (B worlds, P predators, Q prey): ``("predator","state")`` ``[B,P,4]``, ``("prey","state")``
    ``[B,Q,4]`` (x, y, vx, vy), ``("prey","alive")`` ``[B,Q]``, ``(a,"obs_mask",g)`` and
    ``(a,"comm_mask",a)`` for a, g in {predator, prey}, ``("metrics","score")`` and ``("metrics","caught")``
    ``[B,1]``; actions ``(a,"action")`` int64 ``[B,n_a]``; rewards ``(a,"reward")`` ``[B,n_a,1]``; root done flags
    ``[B,1]``.

    ``env.reset(td)`` draws new worlds for those named by ``td["_reset"]`` (all without it) and keeps the
    others; ``env.reset(td, set_state=True)`` starts them from the states ``("predator","state")``,
    ``("prey","state")`` and ``("prey","alive")`` in ``td`` (a group not given is drawn at random).

    ``masks``: ``"dense"`` emits the masks, ``"none"`` the states only (:meth:`neighbour_rule` gives the masks as
    neighbour lists), ``"auto"`` dense while ``(P + Q)²`` is at most 2^18 (UAV recon's threshold), none above.
    """

    _supports_set_state = True  # reset(td, set_state=True) starts from the states in td

    def __init__(self, num_envs: int = 1, n_predators: int = 5, n_prey: int = 5, area_size: float = 100.0,
                 attack_range: float = 8.0, obs_range: float = 30.0, comm_range: float = 100.0,
                 predator_max_speed: float = 10.0, prey_max_speed: float = 12.0, episode_length: int = 100,
                 masks: str = "auto", search_shaping: float = 0.0, shaping_gamma: float = 0.95,
                 seed: int | None = None, device="cpu"):
        self.num_envs = C.check_int("num_envs", num_envs, 1)
        self.n_predators = C.check_int("n_predators", n_predators, 1)
        self.n_prey = C.check_int("n_prey", n_prey, 1)
        self.episode_length = C.check_int("episode_length", episode_length, 1)
        for name in ("area_size", "attack_range", "obs_range", "comm_range", "predator_max_speed",
                     "prey_max_speed"):
            setattr(self, name, C.check_positive(name, locals()[name]))
        self.masks = resolve_masks(masks, (self.n_predators + self.n_prey) ** 2)
        self.search_shaping = C.check_non_negative("search_shaping", search_shaping)
        if not 0.0 <= shaping_gamma <= 1.0:
            raise ValueError(f"shaping_gamma must lie in [0, 1], got {shaping_gamma}")
        self.shaping_gamma = float(shaping_gamma)
        super().__init__(batch_size=torch.Size([self.num_envs]), device=C.check_device(device))
        self._directions = torch.tensor(C.ACTION_DIRECTIONS, device=self.device)
        self._make_specs()
        self._generator = C.make_generator(self.device, seed)
        B, P, Q = self.num_envs, self.n_predators, self.n_prey
        self._predator = torch.zeros(B, P, 4, device=self.device)
        self._prey = torch.zeros(B, Q, 4, device=self.device)
        self._alive = torch.ones(B, Q, dtype=torch.bool, device=self.device)
        self._t = torch.zeros(B, dtype=torch.long, device=self.device)
        self._potential = torch.zeros(B, P, device=self.device)

    @property
    def group_map(self) -> dict[str, list[str]]:
        """TorchRL's group map: agent groups ``predator`` and ``prey`` and their agents' names."""
        return {"predator": [f"predator_{i}" for i in range(self.n_predators)],
                "prey": [f"prey_{i}" for i in range(self.n_prey)]}

    def neighbour_rule(self) -> RangeNeighbours:
        """The mask rule as neighbour lists (what a network reads when ``masks="none"``): the observation range
        across the groups, self-loops within them, the communication range inside each group; dead prey in none."""
        obs, comm = self.obs_range, self.comm_range
        return RangeNeighbours((
            (("predator", "obs_mask", "predator"), None), (("predator", "obs_mask", "prey"), obs),
            (("predator", "comm_mask", "predator"), comm),
            (("prey", "obs_mask", "predator"), obs), (("prey", "obs_mask", "prey"), None),
            (("prey", "comm_mask", "prey"), comm)), alive=("prey",))

    def state_scale(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """``{group: (loc, scale)}`` that map each group's state to about [-1, 1] (centre, half side, max speed)."""
        half = self.area_size / 2
        return {g: (torch.tensor([half, half, 0.0, 0.0]), torch.tensor([half, half, v, v]))
                for g, v in (("predator", self.predator_max_speed), ("prey", self.prey_max_speed))}

    def _make_specs(self) -> None:
        B, P, Q, dev = self.num_envs, self.n_predators, self.n_prey, self.device
        sizes = {"predator": P, "prey": Q}
        groups = {}
        for a, n in sizes.items():
            entries = dict(state=C.state_spec(B, n, 4, dev))
            if self.masks == "dense":
                entries.update(
                    obs_mask=C.group_spec(B, n, dev, **{g: C.mask_spec(B, n, m, dev) for g, m in sizes.items()}),
                    comm_mask=C.group_spec(B, n, dev, **{a: C.mask_spec(B, n, n, dev)}))
            if a == "prey":
                entries["alive"] = Binary(shape=(B, Q), dtype=torch.bool, device=dev)
            groups[a] = C.group_spec(B, n, dev, **entries)
        self.observation_spec = Composite(**groups, metrics=C.metrics_spec(B, METRICS, dev), shape=(B,), device=dev)
        self.action_spec = Composite({a: C.group_spec(B, n, dev, action=C.action_spec(B, n, dev))
                                      for a, n in sizes.items()}, shape=(B,), device=dev)
        self.reward_spec = Composite({a: C.group_spec(B, n, dev, reward=C.reward_spec(B, n, dev))
                                      for a, n in sizes.items()}, shape=(B,), device=dev)
        self.done_spec = C.done_spec(B, dev)

    def _set_seed(self, seed: int | None) -> None:
        self._generator = C.make_generator(self.device, seed)

    def _random_states(self, k: int, n: int) -> torch.Tensor:
        pos = torch.rand(k, n, 2, generator=self._generator, device=self.device) * self.area_size
        return torch.cat([pos, torch.zeros_like(pos)], dim=-1)

    def _reset(self, tensordict=None, set_state: bool = False, **kwargs) -> TensorDict:
        B, P, Q, L = self.num_envs, self.n_predators, self.n_prey, self.area_size
        mask = C.reset_mask(tensordict, self.batch_size, self.device)
        idx = mask.nonzero().squeeze(-1)
        k = idx.numel()
        predator = C.given_state(tensordict if set_state else None, ("predator", "state"), (B, P, 4), L)
        prey = C.given_state(tensordict if set_state else None, ("prey", "state"), (B, Q, 4), L)
        self._predator[idx] = predator[idx].to(self._predator) if predator is not None else self._random_states(k, P)
        self._prey[idx] = prey[idx].to(self._prey) if prey is not None else self._random_states(k, Q)
        alive = None
        if set_state and tensordict is not None and ("prey", "alive") in tensordict.keys(True, True):
            alive = tensordict.get(("prey", "alive"))
            if tuple(alive.shape) != (B, Q) or alive.dtype != torch.bool:
                raise ValueError(f"reset state ('prey', 'alive') must be bool of shape {(B, Q)}, "
                                 f"got {alive.dtype} {tuple(alive.shape)}")
        self._alive[idx] = alive[idx] if alive is not None else True
        self._prey[idx, :, 2:] *= self._alive[idx].unsqueeze(-1)
        self._t[idx] = 0
        if self.search_shaping:
            self._potential = self._search_potential()
        out = self._observation(torch.zeros(B, device=self.device))
        flag = torch.zeros(B, 1, dtype=torch.bool, device=self.device)
        out.update({"done": flag, "terminated": flag.clone(), "truncated": flag.clone()})
        return out

    def _step(self, tensordict) -> TensorDict:
        pred_action = C.check_actions(("predator", "action"), tensordict.get(("predator", "action")))
        prey_action = C.check_actions(("prey", "action"), tensordict.get(("prey", "action")))
        self._predator, _ = C.move(self._predator, pred_action, self.predator_max_speed / 2,
                                   self.predator_max_speed, self.area_size, self._directions)
        moved, _ = C.move(self._prey, prey_action, self.prey_max_speed / 2, self.prey_max_speed,
                          self.area_size, self._directions)
        self._prey = torch.where(self._alive.unsqueeze(-1), moved, self._prey)

        kills, eliminated = self._attacks()
        self._alive = self._alive & ~eliminated
        self._prey[..., 2:] *= self._alive.unsqueeze(-1)
        self._t += 1
        terminated = ~self._alive.any(-1)  # [B]: the last prey fell this timeslot
        score = torch.where(terminated, (self.episode_length - self._t).clamp_min(0).float() / self.episode_length,
                            torch.zeros_like(self._t, dtype=torch.float32))
        pred_reward = ELIMINATION_REWARD * (kills + score.unsqueeze(-1))
        if self.search_shaping:
            potential = self._search_potential()
            pred_reward = pred_reward + self.search_shaping * (self.shaping_gamma * potential - self._potential)
            self._potential = potential
        prey_reward = -ELIMINATION_REWARD * eliminated.float()
        truncated = (self._t >= self.episode_length) & ~terminated

        out = self._observation(score)
        out.update({("predator", "reward"): pred_reward.unsqueeze(-1), ("prey", "reward"): prey_reward.unsqueeze(-1),
                    "done": (terminated | truncated).unsqueeze(-1), "terminated": terminated.unsqueeze(-1),
                    "truncated": truncated.unsqueeze(-1)})
        return out

    def _search_potential(self) -> torch.Tensor:
        """Φ ``[B, P]``: minus each predator's distance to the nearest live prey, in units of ``obs_range``; 0 in a
        world with no live prey."""
        d = C.squared_distance(self._predator[..., :2], self._prey[..., :2])       # [B, P, Q]
        d = d.masked_fill(~self._alive.unsqueeze(1), float("inf")).amin(-1)
        return torch.where(d.isinf(), torch.zeros_like(d), -d.sqrt() / self.obs_range)

    def _attacks(self) -> tuple[torch.Tensor, torch.Tensor]:
        """Rule 2: ``kills`` float ``[B, P]``, the live prey within attack range of each predator, and
        ``eliminated`` bool ``[B, Q]``, the live prey within attack range of some predator."""
        B, P, Q = self.num_envs, self.n_predators, self.n_prey
        pred_pos, prey_pos = self._predator[..., :2], self._prey[..., :2]
        if self.masks == "dense":
            in_range = C.within(pred_pos, prey_pos, self.attack_range) & self._alive.unsqueeze(1)  # [B, P, Q]
            return in_range.sum(-1).float(), in_range.any(1)
        edges = radius_edges(pred_pos, prey_pos, self.attack_range)
        pred, prey = edges.flat(P, Q)
        live = self._alive.reshape(-1)[prey]
        pred, prey = pred[live], prey[live]
        kills = torch.zeros(B * P, device=self.device).index_add_(0, pred, torch.ones_like(pred, dtype=torch.float32))
        eliminated = torch.zeros(B * Q, dtype=torch.bool, device=self.device).index_fill_(0, prey, True)
        return kills.view(B, P), eliminated.view(B, Q)

    def _observation(self, score: torch.Tensor) -> TensorDict:
        """States, masks (``masks="dense"``), the score ``[B]`` and the fraction of prey caught of every world, from
        the current positions."""
        B, P, Q = self.num_envs, self.n_predators, self.n_prey
        alive = self._alive
        out = TensorDict({
            "predator": TensorDict({"state": self._predator.clone()}, batch_size=(B, P)),
            "prey": TensorDict({"state": self._prey.clone(), "alive": alive.clone()}, batch_size=(B, Q)),
            "metrics": TensorDict({"score": score.unsqueeze(-1),
                                   "caught": 1.0 - alive.float().mean(-1, keepdim=True)}, batch_size=(B,)),
        }, batch_size=(B,), device=self.device)
        if self.masks == "none":
            return out
        pred_pos, prey_pos = self._predator[..., :2], self._prey[..., :2]
        pred_prey = C.squared_distance(pred_pos, prey_pos)
        sees_prey = (pred_prey < self.obs_range ** 2) & alive.unsqueeze(1)
        sees_predator = (pred_prey < self.obs_range ** 2).transpose(1, 2) & alive.unsqueeze(-1)
        prey_self = torch.diag_embed(alive)
        prey_comm = C.within(prey_pos, prey_pos, self.comm_range) & alive.unsqueeze(1) & alive.unsqueeze(-1)
        pred_self = torch.eye(P, dtype=torch.bool, device=self.device).expand(B, P, P).clone()
        out["predator", "obs_mask"] = TensorDict({"predator": pred_self, "prey": sees_prey}, batch_size=(B, P))
        out["predator", "comm_mask"] = TensorDict({"predator": C.within(pred_pos, pred_pos, self.comm_range)},
                                                  batch_size=(B, P))
        out["prey", "obs_mask"] = TensorDict({"predator": sees_predator, "prey": prey_self}, batch_size=(B, Q))
        out["prey", "comm_mask"] = TensorDict({"prey": prey_comm}, batch_size=(B, Q))
        return out

    def render_legend(self, width: int = 480):
        """RGB array ``[h, width, 3]`` uint8 naming the marks of :meth:`render`'s frames."""
        from .render import PREDATOR_PREY_LEGEND, legend_strip

        return legend_strip(PREDATOR_PREY_LEGEND, width)

    def render(self, world: int = 0):
        """RGB array ``[H, W, 3]`` uint8 of one world (world 0 by default)."""
        from .render import render_predator_prey

        return render_predator_prey(self._predator[world, :, :2].cpu().numpy(), self._prey[world, :, :2].cpu().numpy(),
                                    self._alive[world].cpu().numpy(), self.area_size, self.attack_range,
                                    title=f"t = {int(self._t[world])}")
