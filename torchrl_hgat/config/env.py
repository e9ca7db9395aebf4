"""Env component: which scenario, how many parallel worlds, and its rules (defaults = paper Tables 1–2)."""
from __future__ import annotations

import importlib.util
from dataclasses import dataclass

from ._field import option


def _resolve(path: str):
    """The object at ``"module:name"`` of the envs, imported by that name when first needed: the config describes
    the envs and imports none of them."""
    module, name = path.split(":")
    return getattr(importlib.import_module(module), name)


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
    masks: str = option("auto", "dense: emit the obs/comm masks; none: emit none (the networks rebuild neighbour "
                                "lists from the states; thousands of UAVs); auto: dense while N*(N+n) <= 2^18",
                        choices=("auto", "dense", "none"))

    def make(self, num_envs: int | None = None, seed: int | None = None, device="cpu"):
        """The :class:`~torchrl_hgat.envs.UAVReconEnv` this config describes."""
        env_class = _resolve("torchrl_hgat.envs:UAVReconEnv")
        kwargs = {k: v for k, v in self.__dict__.items() if k not in ("name", "num_envs")}
        return env_class(num_envs=num_envs or self.num_envs, seed=seed, device=device, **kwargs)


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
    masks: str = option("auto", "dense: emit the obs/comm masks; none: emit none (the networks rebuild neighbour "
                                "lists from the states and prey alive flags; thousands of agents); auto: dense while "
                                "(P+Q)^2 <= 2^18", choices=("auto", "dense", "none"))
    search_shaping: float = option(0.0, "c of the predators' potential-based shaping c*(gamma*phi' - phi), phi = "
                                        "-(distance to the nearest live prey)/obs_range; 0: the paper's rewards", min=0)
    shaping_gamma: float = option(0.95, "gamma of that shaping (set it to algo.gamma: then the optimal policies are "
                                        "the unshaped game's)", min=0, max=1)

    def make(self, num_envs: int | None = None, seed: int | None = None, device="cpu"):
        """The :class:`~torchrl_hgat.envs.PredatorPreyEnv` this config describes."""
        env_class = _resolve("torchrl_hgat.envs:PredatorPreyEnv")
        kwargs = {k: v for k, v in self.__dict__.items() if k not in ("name", "num_envs")}
        return env_class(num_envs=num_envs or self.num_envs, seed=seed, device=device, **kwargs)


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


@dataclass
class VmasConfig:
    """Any VMAS scenario with holonomic agents in the entity layout, through VmasEntityEnv (needs vmas)."""

    class _Scenarios:
        """VMAS's scenario names (``envs.vmas.scenario_names``), read when first checked, so that importing the
        config does not import vmas; empty (no check, the missing extra is reported) without vmas."""

        def __bool__(self) -> bool:
            return importlib.util.find_spec("vmas") is not None

        def __contains__(self, name) -> bool:
            return name in tuple(self)

        def __iter__(self):
            return iter(_resolve("torchrl_hgat.envs.vmas:scenario_names")())

    name: str = option("vmas", "scenario name (set with env=NAME)")
    scenario: str = option("discovery", "the VMAS scenario: any of vmas.scenarios, mpe_scenarios, debug_scenarios "
                                        "whose agents are holonomic (envs/vmas.py)", choices=_Scenarios())
    num_envs: int = option(32, "parallel worlds collected at once (a frame = one world-step)", min=1)
    n_agents: int = option(5, "number of agents (VMAS n_agents): discovery, and every other scenario that takes "
                              "n_agents (balance, navigation, transport, ...; not simple_tag)", min=1)
    n_targets: int = option(7, "discovery: number of targets (VMAS n_targets)", min=1)
    targets_respawn: bool = option(False, "discovery: a covered target reappears elsewhere (VMAS's default); "
                                          "false: it leaves, and the episode ends once every target was covered")
    num_adversaries: int = option(3, "simple_tag: number of adversaries, the chasers (VMAS num_adversaries)", min=1)
    num_good: int = option(1, "simple_tag: number of good agents, the chased (VMAS num_good_agents)", min=1)
    n_landmarks: int = option(2, "simple_tag: number of landmarks, static obstacles (VMAS num_landmarks)", min=1)
    kwargs: str = option("", "further VMAS scenario kwargs, comma-separated name=value with Python literal values "
                             "(e.g. 'package_mass=3,n_packages=2'); not those the fields above set", empty_ok=True)
    obs_range: float = option(0.0, "agents observe entities closer than this; 0: the scenario's "
                                   "(discovery: its lidar range, 0.35; every other: everything, as VMAS observes)",
                              min=0)
    comm_range: float = option(0.0, "agents hear companions closer than this; 0: the scenario's "
                                     "(discovery: its comms range = lidar range, 0.35; every other: everyone)", min=0)
    max_steps: int = option(100, "episode length in steps (truncation)", min=1)
    masks: str = option("auto", "dense: emit the obs/comm masks; none: emit none (the networks rebuild neighbour "
                                "lists from the states; thousands of agents); auto: dense while agents*entities "
                                "<= 2^18", choices=("auto", "dense", "none"))
    pairwise: str = option("auto", "VMAS's passes over pairs of entities (collision forces, lidars, discovery's "
                                   "collision penalty): vmas: VMAS's own Python loops; vectorised: tensor ops over "
                                   "neighbour lists, VMAS's values up to float rounding (worlds of colliding "
                                   "spheres without joints; thousands of agents); auto: vectorised above "
                                   "2^12 agents*entities where supported", choices=("auto", "vmas", "vectorised"))

    def scenario_kwargs(self) -> dict:
        """The VMAS scenario's kwargs: those of the fields for this scenario, then ``kwargs`` parsed."""
        import ast

        from torchrl_hgat.config import ConfigError

        if self.scenario == "discovery":
            out = dict(n_agents=self.n_agents, n_targets=self.n_targets, targets_respawn=self.targets_respawn)
        elif self.scenario == "simple_tag":
            out = dict(num_adversaries=self.num_adversaries, num_good_agents=self.num_good,
                       num_landmarks=self.n_landmarks)
        else:
            takes = _resolve("torchrl_hgat.envs.vmas:scenario_takes")
            out = dict(n_agents=self.n_agents) if takes(self.scenario, "n_agents") else {}
        for item in filter(None, (part.strip() for part in self.kwargs.split(","))):
            key, sep, text = (x.strip() for x in item.partition("="))
            try:
                value = ast.literal_eval(text)
            except (ValueError, SyntaxError):
                value = sep = None
            if not sep or not key.isidentifier():
                raise ConfigError(f"env.kwargs must be name=value pairs with Python literal values, got {item!r}")
            if key in out:
                raise ConfigError(f"env.kwargs sets {key}, which a field of env sets for {self.scenario}")
            out[key] = value
        return out

    def make(self, num_envs: int | None = None, seed: int | None = None, device="cpu"):
        """The :class:`~torchrl_hgat.envs.VmasEntityEnv` this config describes (other scenarios' fields unused)."""
        env_class = _resolve("torchrl_hgat.envs:VmasEntityEnv")
        return env_class(self.scenario, num_envs=num_envs or self.num_envs, obs_range=self.obs_range or None,
                         comm_range=self.comm_range or None, max_steps=self.max_steps, masks=self.masks,
                         pairwise=self.pairwise, device=device, seed=seed, **self.scenario_kwargs())

ENVS = {"uav_recon": UAVReconConfig, "uav_recon_drgn": UAVReconDRGNConfig, "predator_prey": PredatorPreyConfig,
        "vmas": VmasConfig}
