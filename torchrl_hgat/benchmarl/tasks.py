"""This package's envs as BenchMARL tasks: ``TorchrlHgatTask.UAV_RECON``, ``UAV_RECON_DRGN``, ``PREDATOR_PREY``; and
VMAS scenarios in the entity layout, ``VmasEntityTask.DISCOVERY``, ``NAVIGATION`` (:class:`VmasEntityClass`).

What a BenchMARL model sees (``task.observation_spec(env)``) is one float entry per agent group,
``(a, "observation")`` ``[B, n_a, D_a]``: the padded vector of :class:`~torchrl_hgat.transforms.PaddedObservation`
(states scaled by ``env.state_scale()`` to about [-1, 1]): the agent's own state, then each companion's and each
entity's state of the groups it observes, zeros where its ``obs_mask`` is False. It is chosen over a fixed-size
summary because it loses nothing the agent observes (every observed PoI's position, every observed prey's state),
it is the input of the paper's MLP baselines, and BenchMARL's MLP, GRU and GNN models read every leaf of the
group's spec, so this is the only entry there: the masks cannot be mistaken for an observation. ``D_a`` grows
with the numbers of entities, so those models run at the sizes they were trained at.

Kept beside it for :class:`~torchrl_hgat.benchmarl.HgatConfig` (not in the observation spec):

- ``("entities", g)`` float ``[B, n_g, d_g]``: every entity group's states, scaled as above, at the root, where
  BenchMARL keeps it in every group's batch (it drops the other agent groups' own entries);
- ``(a, "obs_mask", g)`` and ``(a, "comm_mask", a)``: the env's masks (docs/contract.md §2).

The env's running metrics (``coverage``, ``fairness``, ``energy``; ``score``, ``caught``) are ``("info", m)``
``[B, 1]``, which BenchMARL logs as ``collection/info/m`` (the mean over the batch of the running value);
:meth:`log_info` adds each finished episode's value as ``collection/episode/m``. The task config is the env config of
:mod:`torchrl_hgat.config.env` without ``name`` and ``num_envs`` (BenchMARL sets the number of worlds).
"""
from __future__ import annotations

import copy
import dataclasses
from typing import Callable

import torch
from tensordict import TensorDictBase
from torchrl.data import Composite
from torchrl.envs import EnvBase, RenameTransform, Transform
from benchmarl.environments import Task, TaskClass, VmasTask
from benchmarl.utils import _read_yaml_config

from ..config.env import ENVS
from ..transforms import PaddedObservation

TASKS = ("uav_recon", "uav_recon_drgn", "predator_prey")
FIXED = ("name", "num_envs", "masks")  # set by BenchMARL (num_envs) or needed by the observation (dense masks)


def default_config(name: str) -> dict:
    """The task config of ``name`` with its defaults (paper Tables 1-2; ``uav_recon_drgn``: the authors' setting)."""
    return {k: v for k, v in dataclasses.asdict(ENVS[name]()).items() if k not in FIXED}


def _unbatched(env: EnvBase, leaf):
    """``leaf`` spec of ``env`` without its batch dims (world 0). (The env's ``full_observation_spec_unbatched``
    fails on predator-prey's nested masks in torchrl 0.15, so leaves are unbatched one by one.)"""
    return leaf[(0,) * env.batch_dims].clone()


class EntityStates(Transform):
    """Writes ``("entities", g)`` ``[B, n_g, d_g]``, the states of every entity group scaled by ``state_scale``
    (``{g: (loc, scale)}``), at reset and after every step."""

    def __init__(self, state_scale: dict) -> None:
        self.scale = {g: tuple(torch.as_tensor(v, dtype=torch.float32) for v in ls) for g, ls in state_scale.items()}
        super().__init__(in_keys=[(g, "state") for g in self.scale], out_keys=[("entities", g) for g in self.scale])

    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        for g, (loc, scale) in self.scale.items():
            s = next_tensordict.get((g, "state"))
            next_tensordict.set(("entities", g), (s - loc.to(s.device)) / scale.to(s.device))
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        for g in self.scale:
            observation_spec[("entities", g)] = observation_spec[(g, "state")].clone()
        return observation_spec


class MetricsAsInfo(RenameTransform):
    """Renames the env's ``("metrics", m)`` to ``("info", m)`` (what BenchMARL's logger reads)."""

    def __init__(self, names) -> None:
        names = list(names)
        super().__init__(in_keys=[("metrics", m) for m in names], out_keys=[("info", m) for m in names])


class TorchrlHgatClass(TaskClass):
    """The BenchMARL task class of this package's envs (the env of a task is ``ENVS[task name]``)."""

    def _env_config(self):
        bad = [k for k in self.config if k in FIXED]
        if bad:
            raise ValueError(f"task config may not set {bad}: BenchMARL sets num_envs, and the observation needs "
                             f"the env's dense masks")
        cls = ENVS[self.name.lower()]
        dense = {"masks": "dense"} if "masks" in {f.name for f in dataclasses.fields(cls)} else {}
        return cls(**self.config, **dense)

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed, device) -> Callable[[], EnvBase]:
        if continuous_actions:
            raise ValueError(f"{self.name} has discrete actions only")
        cfg = copy.deepcopy(self._env_config())
        return lambda: cfg.make(num_envs=num_envs, seed=seed, device=device)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def max_steps(self, env: EnvBase) -> int:
        return self._env_config().episode_length

    def has_render(self, env: EnvBase) -> bool:
        return True

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return env.group_map

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        """The padded vector renamed to ``(a, "observation")``, the scaled ``("entities", g)``, metrics as info."""
        groups = list(env.group_map)
        return [PaddedObservation.from_env(env),
                RenameTransform([(a, "padded_obs") for a in groups], [(a, "observation") for a in groups]),
                EntityStates(env.state_scale()),
                MetricsAsInfo(env.full_observation_spec["metrics"].keys())]

    def observation_spec(self, env: EnvBase) -> Composite:
        """``{a: {"observation": [n_a, D_a]}}`` only (unbatched)."""
        spec = env.full_observation_spec
        return Composite({a: Composite({"observation": _unbatched(env, spec[(a, "observation")])},
                                       shape=spec[a].shape[env.batch_dims:]) for a in env.group_map})

    def info_spec(self, env: EnvBase) -> Composite:
        """``{"info": {m: [1]}}`` (unbatched)."""
        info = env.full_observation_spec["info"]
        return Composite({"info": Composite({m: _unbatched(env, v) for m, v in info.items()})})

    def state_spec(self, env: EnvBase) -> None:
        return None

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    def action_mask_spec(self, env: EnvBase) -> None:
        return None

    @staticmethod
    def env_name() -> str:
        return "torchrl_hgat"

    @staticmethod
    def log_info(batch: TensorDictBase) -> dict[str, float]:
        """``collection/episode/m``: the mean over the episodes that ended in ``batch`` of their final metric m."""
        done, info = batch.get(("next", "done")).squeeze(-1), batch.get(("next", "info"), None)
        if info is None or not done.any():
            return {}
        return {f"collection/episode/{m}": v.squeeze(-1)[done].float().mean().item() for m, v in info.items()}


class TorchrlHgatTask(Task):
    """Enum of this package's tasks; ``get_task(config)`` or ``get_from_yaml(path)`` give the :class:`TorchrlHgatClass`
    (no ``path``: the defaults of the env config dataclass, :func:`default_config`)."""

    UAV_RECON = None
    UAV_RECON_DRGN = None
    PREDATOR_PREY = None

    @staticmethod
    def associated_class():
        return TorchrlHgatClass

    def get_from_yaml(self, path: str | None = None) -> TorchrlHgatClass:
        config = default_config(self.name.lower())
        if path is not None:
            config.update(_read_yaml_config(path))
        ENVS[self.name.lower()](**config)  # type check: unknown fields raise TypeError
        return self.get_task(config=config)


class VmasEntityClass(TorchrlHgatClass):
    """A VMAS scenario with BenchMARL's VMAS task config (``benchmarl/conf/task/vmas/<name>.yaml``: ``max_steps``
    and the scenario's kwargs) through :class:`~torchrl_hgat.envs.VmasEntityEnv`, so that every model reads what it
    needs from one env:

    - ``(a, "observation")`` ``[B, n_a, D_a]``: VMAS's own observation, the one BenchMARL's ``VmasTask`` gives
      its MLP and GNN (the observation spec holds it only);
    - ``("entities", g)``, ``(a, "obs_mask", g)``, ``(a, "comm_mask", a)``: the entity layout for HGAT, as for
      :class:`TorchrlHgatClass` (ranges: the scenario's, docs envs/vmas.py);
    - ``("info", m)``: the env's metrics (discovery: ``covered``; navigation: none).

    Actions are ``VmasEntityEnv``'s 5 (+x, -x, +y, -y, none), not the 9 of BenchMARL's discrete ``VmasTask``.
    """

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed, device) -> Callable[[], EnvBase]:
        if continuous_actions:
            raise ValueError(f"{self.name} through VmasEntityEnv has discrete actions only")
        from ..envs import VmasEntityEnv  # needs vmas (the vmas extra)

        config = copy.deepcopy(self.config)
        max_steps = config.pop("max_steps")
        return lambda: VmasEntityEnv(self.name.lower(), num_envs=num_envs, max_steps=max_steps, masks="dense",
                                     seed=seed, device=device, **config)

    def max_steps(self, env: EnvBase) -> int:
        return self.config["max_steps"]

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        """The scaled ``("entities", g)``; the metrics as info where the scenario has any."""
        metrics = list(env.full_observation_spec["metrics"].keys())
        return [EntityStates(env.state_scale())] + ([MetricsAsInfo(metrics)] if metrics else [])

    def info_spec(self, env: EnvBase) -> Composite | None:
        return super().info_spec(env) if "info" in env.full_observation_spec.keys() else None

    @staticmethod
    def env_name() -> str:
        return "vmas_entity"


class VmasEntityTask(Task):
    """Enum of the VMAS scenarios as :class:`VmasEntityClass`; ``get_from_yaml(path)`` reads BenchMARL's VMAS task
    yaml (no ``path``: BenchMARL's own ``conf/task/vmas/<name>.yaml``)."""

    DISCOVERY = None
    NAVIGATION = None

    @staticmethod
    def associated_class():
        return VmasEntityClass

    def get_from_yaml(self, path: str | None = None) -> VmasEntityClass:
        return self.get_task(config=dict(VmasTask[self.name].get_from_yaml(path).config))
