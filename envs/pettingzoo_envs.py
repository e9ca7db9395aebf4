"""PettingZoo ``ParallelEnv`` views of UAV recon and predator–prey: one world each, the native rules.

Each class holds a native env with ``num_envs=1`` (:class:`UAVReconEnv`, :class:`PredatorPreyEnv`; its
constructor's keyword arguments are forwarded) and translates its TensorDicts to PettingZoo's dicts; the
rules live only in the native env (docs/contract.md §5, §6).

Agents are the native ``group_map``'s names, group by group: ``uav_0 .. uav_{N-1}``;
``predator_0 .. predator_{P-1}``, then ``prey_0 .. prey_{Q-1}``. The group is the name's prefix.

Observation of agent i of agent group a, a dict (``gymnasium.spaces.Dict``), from the native keys:

| key | space, shape | native key |
| --- | --- | --- |
| ``"self"`` | Box float32 ``[d_a]`` | row i of ``(a, "state")`` |
| ``g`` for every entity group g | Box float32 ``[n_g, d_g]`` | ``(g, "state")`` |
| ``f"obs_mask_{g}"`` for every entity group g | Box bool ``[n_g]`` | row i of ``(a, "obs_mask", g)`` |
| ``f"comm_mask_{a}"`` | Box bool ``[n_a]`` | row i of ``(a, "comm_mask", a)`` |
| ``"prey_alive"`` (predator–prey) | Box bool ``[Q]`` | ``("prey", "alive")`` |

UAV recon: ``self`` [4], ``uav`` [N, 4], ``poi`` [n, 2], ``obs_mask_uav`` [N], ``obs_mask_poi`` [n],
``comm_mask_uav`` [N]. Predator–prey: ``self`` [4], ``predator`` [P, 4], ``prey`` [Q, 4], ``prey_alive`` [Q],
``obs_mask_predator`` [P], ``obs_mask_prey`` [Q], and ``comm_mask_predator`` [P] or ``comm_mask_prey`` [Q].
States are ``(x, y, vx, vy)`` (PoIs ``(x, y)``) in world units: positions bounded by ``[0, area_size]``,
velocities unbounded. Masks are Box ``bool`` (MultiBinary would reach TorchRL as int8). The mask rows are
those the native env emits: ``UAVReconParallelEnv`` asks for ``masks="dense"`` unless given ``masks="none"``,
under which the observation holds the states only. The agents' observations of one step share their state arrays (no per-agent copy).

Actions: ``Discrete(5)`` per agent (docs/contract.md §1); every agent of ``agents`` must act.
Rewards: the native per-agent reward as a float. The episode ends for every agent at once: all
``terminations`` (predator–prey: the last prey fell) or all ``truncations`` (timeslot T) are True, and
``agents`` becomes empty. An eliminated prey stays an agent until then, as in the native env (it has no done
flag of its own): ``prey_alive`` and its masks mark it, and its actions are ignored.
Infos: every agent gets the world's running metrics (``coverage``, ``fairness``, ``energy``; ``score``) as
floats at every reset (0) and step; at the final step they are the episode's metrics.

TorchRL: ``PettingZooWrapper(env)`` (parallel; its default grouping by name prefix gives the native
``group_map``; ``use_mask=False`` suffices, as no agent leaves mid-episode) turns the Dict observations into
``(a, "observation", key)`` ``[n_a, ...]``, with ``(a, "reward")`` ``[n_a, 1]`` and ``(a, "info", metric)`` ``[n_a]``.
"""
from __future__ import annotations

import functools

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from tensordict import TensorDict

from ._common import N_ACTIONS
from .predator_prey import PredatorPreyEnv
from .uav_recon import UAVReconEnv

__all__ = ["UAVReconParallelEnv", "PredatorPreyParallelEnv"]

RENDER_MODES = (None, "rgb_array")


class _NativeParallelEnv(ParallelEnv):
    """A ``ParallelEnv`` over one world of the native env ``native_cls(num_envs=1, **env_kwargs)``."""

    native_cls: type

    def __init__(self, render_mode: str | None = None, **env_kwargs):
        if render_mode not in RENDER_MODES:
            raise ValueError(f"render_mode must be one of {RENDER_MODES}, got {render_mode!r}")
        if env_kwargs.pop("num_envs", 1) != 1:
            raise ValueError("num_envs must be 1: a PettingZoo env holds one world "
                             f"(use {self.native_cls.__name__} for vectorised worlds)")
        self.render_mode = render_mode
        self.native_env = self.native_cls(num_envs=1, **env_kwargs)
        self._group_map = self.native_env.group_map
        self.possible_agents = [name for names in self._group_map.values() for name in names]
        self.agents = []
        spec = self.native_env.observation_spec
        self._sizes = {g: spec[g].shape[1] for g in spec.keys() if g != "metrics"}  # entity group -> n_g
        self._state_dims = {g: spec[g, "state"].shape[-1] for g in self._sizes}
        self._alive_groups = [g for g in self._sizes if "alive" in spec[g].keys()]
        self._mask_keys = {a: [(kind, g) for kind in ("obs_mask", "comm_mask") if kind in spec[a].keys()
                               for g in spec[a, kind].keys()] for a in self._group_map}
        self._metrics = list(spec["metrics"].keys())

    # ---------------------------------------------------------------- spaces
    @functools.lru_cache(maxsize=None)
    def observation_space(self, agent: str) -> spaces.Dict:
        group = self._group_of(agent)
        area = self.native_env.area_size
        entries = {"self": self._state_box(self._state_dims[group], (), area)}
        entries.update({g: self._state_box(d, (self._sizes[g],), area) for g, d in self._state_dims.items()})
        entries.update({f"{g}_alive": self._flag_box(self._sizes[g]) for g in self._alive_groups})
        entries.update({f"{kind}_{g}": self._flag_box(self._sizes[g]) for kind, g in self._mask_keys[group]})
        return spaces.Dict(entries)

    @functools.lru_cache(maxsize=None)
    def action_space(self, agent: str) -> spaces.Discrete:
        self._group_of(agent)
        return spaces.Discrete(N_ACTIONS)

    @staticmethod
    def _state_box(dim: int, lead: tuple[int, ...], area_size: float) -> spaces.Box:
        """Box float32 ``[*lead, dim]``: positions in ``[0, area_size]``, velocities unbounded."""
        low = np.array([0.0, 0.0, -np.inf, -np.inf], dtype=np.float32)[:dim]
        high = np.array([area_size, area_size, np.inf, np.inf], dtype=np.float32)[:dim]
        shape = (*lead, dim)
        return spaces.Box(np.broadcast_to(low, shape), np.broadcast_to(high, shape), shape, np.float32)

    @staticmethod
    def _flag_box(n: int) -> spaces.Box:
        return spaces.Box(0, 1, (n,), dtype=bool)

    def _group_of(self, agent: str) -> str:
        if agent not in self.possible_agents:
            raise ValueError(f"unknown agent {agent!r}; the agents are {self.possible_agents}")
        return agent.rsplit("_", 1)[0]

    # ------------------------------------------------------------ stepping
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Draw a new world (``seed`` reseeds the native env first; ``options`` is unused) -> (obs, infos)."""
        if seed is not None:
            self.native_env.set_seed(seed)
        world = self.native_env.reset()[0].cpu().numpy()
        self.agents = list(self.possible_agents)
        return self._translate(world)

    def step(self, actions: dict):
        """Step every agent of ``agents`` with ``actions`` {agent: 0..4}.

        Returns (obs, rewards, terminations, truncations, infos), each keyed by agent.
        """
        if not self.agents:
            raise RuntimeError("step() needs a running episode: call reset() first")
        missing = [agent for agent in self.agents if agent not in actions]
        unknown = sorted(set(actions) - set(self.agents))
        if missing or unknown:
            raise ValueError(f"actions must name every agent of env.agents exactly; "
                             f"missing {missing}, unknown {unknown}")
        action = TensorDict({(a, "action"): torch.as_tensor(np.asarray([actions[name] for name in names]))[None]
                             for a, names in self._group_map.items()}, batch_size=[1], device=self.native_env.device)
        out = self.native_env.step(action)["next"]
        world = out[0].cpu().numpy()
        obs, infos = self._translate(world)
        rewards = {}
        for a, names in self._group_map.items():
            rewards.update(zip(names, world[a]["reward"][:, 0].tolist()))
        terminated, truncated = bool(world["terminated"][0]), bool(world["truncated"][0])
        terminations = dict.fromkeys(self.agents, terminated)
        truncations = dict.fromkeys(self.agents, truncated)
        if terminated or truncated:
            self.agents = []
        return obs, rewards, terminations, truncations, infos

    def _translate(self, world: dict) -> tuple[dict, dict]:
        """Per-agent observations and infos from ``world``, the native output of world 0 as nested numpy dicts."""
        shared = {g: world[g]["state"] for g in self._sizes}
        shared.update({f"{g}_alive": world[g]["alive"] for g in self._alive_groups})
        metrics = {m: float(world["metrics"][m][0]) for m in self._metrics}
        obs, infos = {}, {}
        for a, names in self._group_map.items():
            rows = {f"{kind}_{g}": world[a][kind][g] for kind, g in self._mask_keys[a]}  # [n_a, n_g] each
            for i, name in enumerate(names):
                obs[name] = {"self": shared[a][i], **shared, **{key: row[i] for key, row in rows.items()}}
                infos[name] = dict(metrics)
        return obs, infos

    # ---------------------------------------------------------------- other
    def render(self):
        """The native env's frame, uint8 ``[H, W, 3]``, under ``render_mode="rgb_array"``; else None and a warning."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() was called without a render_mode; pass render_mode='rgb_array'")
            return None
        return self.native_env.render()

    def close(self):
        self.native_env.close(raise_if_closed=False)


class UAVReconParallelEnv(_NativeParallelEnv):
    """UAV recon as a PettingZoo ``ParallelEnv`` over one world; keyword arguments are :class:`UAVReconEnv`'s.

    ``masks`` defaults to ``"dense"`` here (the native default ``"auto"`` drops the mask rows above a few hundred
    UAVs); pass ``masks="none"`` for observations of the states only.
    """

    native_cls = UAVReconEnv
    metadata = {"name": "uav_recon_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, render_mode: str | None = None, masks: str = "dense", **env_kwargs):
        super().__init__(render_mode, masks=masks, **env_kwargs)


class PredatorPreyParallelEnv(_NativeParallelEnv):
    """Predator–prey as a PettingZoo ``ParallelEnv`` over one world; keywords are :class:`PredatorPreyEnv`'s."""

    native_cls = PredatorPreyEnv
    metadata = {"name": "predator_prey_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}
