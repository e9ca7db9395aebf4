"""Env component: which scenario, how many parallel worlds, and its rules (defaults = paper Tables 1–2)."""
from __future__ import annotations

from dataclasses import dataclass

from ._field import option


@dataclass
class UAVReconConfig:
    """UAV recon (cooperative), paper Table 1."""

    name: str = option("uav_recon", "scenario name (set with env=NAME)")
    num_envs: int = option(32, "parallel worlds collected at once (a frame = one world-step)", min=1)
    n_uavs: int = option(20, "number of UAVs N", min=1)
    n_pois: int = option(120, "number of points of interest n", min=1)
    area_size: float = option(200.0, "side of the square area", gt=0)
    recon_range: float = option(10.0, "a PoI closer than this to a UAV is covered", gt=0)
    obs_range: float = option(15.0, "a UAV observes UAVs and PoIs closer than this", gt=0)
    comm_range: float = option(30.0, "a UAV hears UAVs closer than this", gt=0)
    max_speed: float = option(10.0, "maximum speed per timeslot", gt=0)
    acc: float = option(5.0, "acceleration of each action", min=0)
    hover_energy: float = option(0.5, "E_h, energy of hovering per timeslot", min=0)
    move_energy: float = option(0.5, "E_m, energy of moving at max_speed per timeslot", min=0)
    penalty: float = option(1.0, "p, paid in a timeslot a UAV hits the border", min=0)
    eta1: float = option(1.0, "weight of the individual reward", min=0)
    eta2: float = option(0.1, "weight of the shared reward", min=0)
    episode_length: int = option(100, "T, timeslots per episode", min=1)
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
    num_envs: int = option(32, "parallel worlds collected at once (a frame = one world-step)", min=1)
    n_predators: int = option(5, "number of predators", min=1)
    n_prey: int = option(5, "number of prey", min=1)
    area_size: float = option(100.0, "side of the square area", gt=0)
    attack_range: float = option(8.0, "a prey closer than this to a predator is eliminated", gt=0)
    obs_range: float = option(30.0, "agents observe adversaries closer than this", gt=0)
    comm_range: float = option(100.0, "agents hear companions closer than this", gt=0)
    predator_max_speed: float = option(10.0, "maximum predator speed (acceleration = half of it)", gt=0)
    prey_max_speed: float = option(12.0, "maximum prey speed (acceleration = half of it)", gt=0)
    episode_length: int = option(100, "T, timeslots per episode", min=1)

    def make(self, num_envs: int | None = None, seed: int | None = None, device="cpu"):
        """The :class:`~torchrl_hgat.envs.PredatorPreyEnv` this config describes."""
        from torchrl_hgat.envs import PredatorPreyEnv

        kwargs = {k: v for k, v in self.__dict__.items() if k not in ("name", "num_envs")}
        return PredatorPreyEnv(num_envs=num_envs or self.num_envs, seed=seed, device=device, **kwargs)


@dataclass
class UAVReconDRGNConfig(UAVReconConfig):
    """UAV recon in the authors' earlier public setting: clustered PoIs, max speed 4, acceleration 2.

    Inferred from their code (yerfor/Soft-DRGN, ``scenarios/continuous_uav_mbs.py``: 3 Gaussian hot spots of
    PoIs; a UAV at its "10 m/s" moves 0.02 of the side per timeslot, 4 of 200), not stated by the paper,
    whose Table 1 (``env=uav_recon``) stays the default. Every field can still be overridden.
    """

    name: str = option("uav_recon_drgn", "scenario name (set with env=NAME)")
    max_speed: float = option(4.0, "maximum speed per timeslot (Soft-DRGN: 0.02 of the side)", gt=0)
    acc: float = option(2.0, "acceleration of each action", min=0)
    poi_distribution: str = option("clustered", "PoI layout", choices=("uniform", "clustered"))


ENVS = {"uav_recon": UAVReconConfig, "uav_recon_drgn": UAVReconDRGNConfig, "predator_prey": PredatorPreyConfig}
