"""Env component: which scenario, how many parallel worlds, and its rules (defaults = paper Tables 1–2)."""
from __future__ import annotations

from dataclasses import dataclass

from ._field import option


@dataclass
class UAVReconConfig:
    """UAV recon (cooperative), paper Table 1."""

    name: str = option("uav_recon", "scenario name (set with env=NAME)")
    num_envs: int = option(32, "parallel worlds collected at once (a frame = one world-step)")
    n_uavs: int = option(20, "number of UAVs N")
    n_pois: int = option(120, "number of points of interest n")
    area_size: float = option(200.0, "side of the square area")
    recon_range: float = option(10.0, "a PoI closer than this to a UAV is covered")
    obs_range: float = option(15.0, "a UAV observes UAVs and PoIs closer than this")
    comm_range: float = option(30.0, "a UAV hears UAVs closer than this")
    max_speed: float = option(10.0, "maximum speed per timeslot")
    acc: float = option(5.0, "acceleration of each action")
    hover_energy: float = option(0.5, "E_h, energy of hovering per timeslot")
    move_energy: float = option(0.5, "E_m, energy of moving at max_speed per timeslot")
    penalty: float = option(1.0, "p, paid in a timeslot a UAV hits the border")
    eta1: float = option(1.0, "weight of the individual reward")
    eta2: float = option(0.1, "weight of the shared reward")
    episode_length: int = option(100, "T, timeslots per episode")
    poi_distribution: str = option("uniform", "PoI layout", choices=("uniform", "clustered"))

    def make(self, num_envs: int | None = None, seed: int | None = None, device="cpu"):
        """The :class:`~torchrl_hgat.envs.UAVReconEnv` this config describes."""
        from torchrl_hgat.envs import UAVReconEnv

        kwargs = {k: v for k, v in self.__dict__.items() if k not in ("name", "num_envs")}
        return UAVReconEnv(num_envs=num_envs or self.num_envs, seed=seed, device=device, **kwargs)


@dataclass
class PredatorPreyConfig:
    """Predator–prey (competitive), paper Table 2."""

    name: str = option("predator_prey", "scenario name (set with env=NAME)")
    num_envs: int = option(32, "parallel worlds collected at once (a frame = one world-step)")
    n_predators: int = option(5, "number of predators")
    n_prey: int = option(5, "number of prey")
    area_size: float = option(100.0, "side of the square area")
    attack_range: float = option(8.0, "a prey closer than this to a predator is eliminated")
    obs_range: float = option(30.0, "agents observe adversaries closer than this")
    comm_range: float = option(100.0, "agents hear companions closer than this")
    predator_max_speed: float = option(10.0, "maximum predator speed (acceleration = half of it)")
    prey_max_speed: float = option(12.0, "maximum prey speed (acceleration = half of it)")
    episode_length: int = option(100, "T, timeslots per episode")

    def make(self, num_envs: int | None = None, seed: int | None = None, device="cpu"):
        """The :class:`~torchrl_hgat.envs.PredatorPreyEnv` this config describes."""
        from torchrl_hgat.envs import PredatorPreyEnv

        kwargs = {k: v for k, v in self.__dict__.items() if k not in ("name", "num_envs")}
        return PredatorPreyEnv(num_envs=num_envs or self.num_envs, seed=seed, device=device, **kwargs)


ENVS = {"uav_recon": UAVReconConfig, "predator_prey": PredatorPreyConfig}
