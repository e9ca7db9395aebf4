"""VMAS scenarios in the layout of docs/contract.md §2: ``VmasEntityEnv``, a TorchRL ``VmasEnv`` that adds
group-keyed entity states, observation/communication masks and metrics to VMAS's own outputs.

Any VMAS scenario (:func:`scenario_names`: ``vmas.scenarios``, ``mpe_scenarios``, ``debug_scenarios``) whose
agents have holonomic dynamics. Agent groups are VMAS's agent names without their index (``agent_3`` ->
``agent``); every other entity of the VMAS world (``world.landmarks``: targets, goals, packages, walls, ...)
is in an entity group named the same way (``"goal 0"`` -> ``goal``, ``"package"`` -> ``package``).

Scenarios with their own ranges or metrics:

- ``discovery``: agent group ``agent`` (VMAS ``n_agents``), entity group ``target`` (``n_targets``). Default
  observation and communication range: the scenario's ``lidar_range`` (VMAS: 0.35, also its ``_comms_range``).
  With ``targets_respawn=False`` a covered target leaves the world as VMAS moves it (far outside) and is then
  observed by nobody; the episode terminates when every target has been covered (VMAS's ``done``).
  Metric ``("metrics","covered")``: coverings so far / ``n_targets`` (the fraction of targets found when they
  do not respawn; with respawning targets every covering counts, so it may exceed 1).
- ``simple_tag``: agent groups ``adversary`` (``num_adversaries``) and ``agent`` (``num_good_agents``),
  entity group ``landmark`` (``num_landmarks``). VMAS gives every agent the positions of all entities, so the
  default ranges are infinite (everyone observes and hears everyone). Metric ``("metrics","catches")``:
  adversary–agent collisions per step so far (pairs closer than the sum of their radii after the step; with
  VMAS's ``respawn_at_catch=True`` a caught agent has already moved away and is not counted).

Every other scenario observes and hears everything by default (infinite ranges: VMAS gives its agents the
goals, packages and lines at any distance; a lidar such as navigation's senses only collisions), and has no
metric of its own: ``("metrics")`` is empty and VMAS's ``(a, "info")`` carries what the scenario reports. E.g.

- ``balance``: ``agent`` (``n_agents``, 3), ``goal`` (1), ``package`` (1, movable), ``line`` (1, movable),
  ``floor`` (1); info ``pos_rew``, ``ground_rew``.
- ``navigation``: ``agent`` (``n_agents``, 4), ``goal`` (one per agent).
- ``transport``: ``agent`` (``n_agents``, 4), ``goal`` (1), ``package`` (``n_packages``, 1, movable).

Actions: our 5 (``envs.ACTION_DIRECTIONS``: +x, −x, +y, −y, none) map onto VMAS's flat discrete action
(the product of the agent's ``discrete_action_nvec``, e.g. ``[3, 3]`` flattened to 9 as ``3·i_x + i_y``,
index 0 stay, 1 −u, 2 +u) as :func:`vmas_actions` (:data:`VMAS_ACTIONS` for ``[3, 3]``); further action
dimensions (rotation, communication) stay at index 0. VMAS then applies ``±u_range·u_multiplier`` as a force
on that axis.

States are VMAS's world frame as it is (``entity.state.pos``, ``.vel``), read from ``env._env.world`` after
every step: ``(x, y, vx, vy)`` for agents and movable entities (``package``, ``line``), ``(x, y)`` for fixed
ones (rotations are not included). Where every agent of a group has a goal of its own (VMAS's ``agent.goal``:
navigation), the group's state adds the agent's goal relative to it, ``(x, y, vx, vy, gx − x, gy − y)``, because
the ``goal`` group alone does not say whose goal each one is (VMAS's observation holds the same relative position). Ranges are strict (distance ``<`` range, centre to centre; a line's centre
is its midpoint); every agent observes and hears itself; an agent observes the entities of every group (agent
groups included) within ``obs_range`` and hears the agents of its own group within ``comm_range``.
The episode is truncated after ``max_steps`` steps (VMAS runs without its own horizon, so that its ``done``
is termination only). VMAS's per-agent ``(g, "observation")`` and ``(g, "info")`` stay as TorchRL's
``VmasEnv`` writes them. Worlds that end are reset with VMAS's ``reset_at``, one world at a time (VMAS's
scenarios reset a single index).

``pairwise="vectorised"`` replaces VMAS's three passes over pairs of entities in Python (collision forces, lidars,
discovery's collision penalty; :mod:`~torchrl_hgat.envs.vmas_pairwise`) by tensor ops over neighbour lists, with
VMAS's values up to float rounding: without it a discovery step at 1,000 agents takes minutes. ``"auto"`` (the
default) does so where a world has more than 2^12 agents × entities (discovery from 42 agents: at 100 a step is 14×
faster, at 1,000 it takes 0.7 s) and its colliding entities are spheres without joints (discovery, simple_tag,
navigation, ...); smaller worlds, VMAS's usual sizes, keep VMAS's own passes, bit for bit. ``"vmas"`` never.

``masks="none"`` (for thousands of agents) emits no masks: the networks rebuild their neighbour lists from the states
with :meth:`VmasEntityEnv.neighbour_rule`, the same rule; discovery without respawning targets then writes
``("target","alive")`` ``[B, n_targets]`` (False once covered), which the rule reads. ``"auto"`` (the default) is
dense while agents × entities of a world is at most 2^18 (UAV recon's threshold), none above.
"""
from __future__ import annotations

import importlib
import inspect
import math
import re

import torch
from tensordict import TensorDict
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs.libs.vmas import VmasEnv

from . import _common as C
from . import vmas_pairwise
from .neighbours import RangeNeighbours, resolve_masks

METRICS = {"discovery": ("covered",), "simple_tag": ("catches",)}
#: scenario -> its attributes holding the default (obs_range, comm_range); other scenarios: infinite.
RANGES = {"discovery": ("_lidar_range", "_comms_range")}
#: VMAS dynamics whose first two action dimensions are forces along x and y.
HOLONOMIC = ("Holonomic", "HolonomicWithRotation")


def scenario_names() -> tuple[str, ...]:
    """Every scenario VMAS (and TorchRL's ``VmasEnv``) can build, sorted."""
    return tuple(sorted(VmasEnv.available_envs))


def scenario_takes(scenario: str, kwarg: str) -> bool:
    """Whether the VMAS scenario's ``make_world`` reads ``kwarg`` (VMAS scenarios pop their kwargs by name)."""
    load = importlib.import_module("vmas.scenarios").load  # the module; ``vmas.scenarios`` is VMAS's name list
    return f'"{kwarg}"' in inspect.getsource(load(f"{scenario}.py").Scenario.make_world)


def vmas_actions(nvec) -> tuple[int, ...]:
    """VMAS's flat discrete action of each of our 5 actions (+x, −x, +y, −y, none) for an agent whose action
    dimensions have ``nvec`` choices each (``discrete_action_nvec``, then VMAS's communication size if any):
    index ``n−1`` is +u, 1 is −u, 0 stays, on x (dimension 0) and y (dimension 1)."""
    stride = [math.prod(nvec[i + 1:]) for i in range(len(nvec))]
    return ((nvec[0] - 1) * stride[0], stride[0], (nvec[1] - 1) * stride[1], stride[1], 0)


#: :func:`vmas_actions` of VMAS's default ``[3, 3]``.
VMAS_ACTIONS = vmas_actions((3, 3))


def _group_name(name: str) -> str:
    """The name up to its first index: ``"agent_3"`` -> ``"agent"``, ``"landmark 0"`` -> ``"landmark"``,
    ``"ceil 1 0"`` -> ``"ceil"``, ``"joint agent_0 agent_1"`` -> ``"joint agent"`` (VMAS's ``<name>_<int>``)."""
    return re.sub(r"[ _]?\d.*$", "", name) or name


class VmasEntityEnv(VmasEnv):
    """A VMAS scenario over ``num_envs`` worlds emitting the entity layout of docs/contract.md §2.

    Keys (B worlds; agent groups a, entity groups g = agent groups + landmark groups): ``(a, "state")``
    ``[B, n_a, 4]`` (x, y, vx, vy; ``[B, n_a, 6]`` with the own goal's relative position where agents have goals),
    ``(g, "state")`` ``[B, n_g, 4]`` for movable landmark groups and
    ``[B, n_g, 2]`` (x, y) for fixed ones,
    ``(a, "obs_mask", g)`` ``[B, n_a, n_g]``, ``(a, "comm_mask", a)`` ``[B, n_a, n_a]``,
    ``("metrics", m)`` ``[B, 1]`` (:data:`METRICS`; none for other scenarios), VMAS's ``(a, "observation")``
    ``[B, n_a, d]`` and ``(a, "info")``;
    actions ``(a, "action")`` int64 ``[B, n_a]`` in 0..4; rewards ``(a, "reward")`` ``[B, n_a, 1]`` (VMAS's);
    root ``done/terminated/truncated`` ``[B, 1]``.

    Args:
        scenario: one of :func:`scenario_names` whose agents are holonomic (``ValueError`` otherwise).
        num_envs: B, worlds stepped together.
        obs_range, comm_range: ranges of the masks; None -> the scenario's (module docstring).
        max_steps: episode length (truncation).
        masks: ``"dense"`` (emit the masks), ``"none"`` (states only; :meth:`neighbour_rule`) or ``"auto"``.
        pairwise: ``"vmas"`` (VMAS's own pairwise passes), ``"vectorised"`` (ours; module docstring) or ``"auto"``.
        device, seed: VMAS's device and seed (None: drawn from torch's global RNG).
        **scenario_kwargs: passed to the VMAS scenario (e.g. ``n_agents``, ``n_targets``, ``num_adversaries``).
    """

    def __init__(self, scenario: str, num_envs: int = 32, obs_range: float | None = None,
                 comm_range: float | None = None, max_steps: int = 100, masks: str = "auto", pairwise: str = "auto",
                 device="cpu", seed: int | None = None, **scenario_kwargs):
        if scenario not in scenario_names():
            raise ValueError(f"scenario must be one of {scenario_names()}, got {scenario!r}")
        num_envs = C.check_int("num_envs", num_envs, 1)
        self.episode_length = self.max_steps = C.check_int("max_steps", max_steps, 1)
        self._ranges = {"obs_range": None if obs_range is None else C.check_positive("obs_range", obs_range),
                        "comm_range": None if comm_range is None else C.check_positive("comm_range", comm_range)}
        self._masks_arg = masks  # resolved in _make_specs, once the world's sizes are known
        self._pairwise_arg = pairwise  # resolved (and checked) once the world is made, in _build_env
        if seed is None:
            seed = int(torch.randint(0, 2**31 - 1, (1,)).item())
        super().__init__(scenario, num_envs=num_envs, continuous_actions=False, categorical_actions=True,
                         max_steps=None, seed=seed, device=C.check_device(device), **scenario_kwargs)
        self._count = torch.zeros(num_envs, device=self.device)  # coverings / catches so far in the episode

    def _build_env(self, scenario: str, **kwargs):
        """VMAS's env of ``scenario``, its pairwise passes replaced (``pairwise``) before its first reset."""
        loaded = importlib.import_module("vmas.scenarios").load(f"{scenario}.py").Scenario()
        make_world = loaded.make_world

        def make_world_and_install(batch_dim, device, **scenario_kwargs):
            world = make_world(batch_dim, device, **scenario_kwargs)
            entries = len(world.agents) * len(world.entities)
            self.pairwise = vmas_pairwise.resolve_pairwise(self._pairwise_arg, world, entries)
            if self.pairwise == "vectorised":
                vmas_pairwise.install(world, loaded, scenario)
            return world

        loaded.make_world = make_world_and_install
        env = super()._build_env(loaded, **kwargs)
        self.scenario_name = scenario
        return env

    # ------------------------------------------------------------------------------------------ specs
    def _get_default_group_map(self, agent_names: list[str]) -> dict[str, list[str]]:
        """Agent groups by VMAS name prefix: ``{"agent": [...]}``; ``{"adversary": [...], "agent": [...]}``."""
        groups: dict[str, list[str]] = {}
        for name in agent_names:
            groups.setdefault(_group_name(name), []).append(name)
        return groups

    def _make_specs(self, env) -> None:
        defaults = [getattr(env.scenario, attr) for attr in RANGES.get(self.scenario_name, ())] or [math.inf] * 2
        self.obs_range = self._ranges["obs_range"] or defaults[0]
        self.comm_range = self._ranges["comm_range"] or defaults[1]
        super()._make_specs(env)
        world = env.world
        self._agents = {a: [self.agents[self.agent_names_to_indices_map[n]] for n in names]
                        for a, names in self.group_map.items()}
        self._landmarks: dict[str, list] = {}
        for landmark in world.landmarks:
            self._landmarks.setdefault(_group_name(landmark.name), []).append(landmark)
        clash = sorted(set(self._agents) & set(self._landmarks))
        if clash:
            raise ValueError(f"{self.scenario_name}: landmark groups {clash} have the names of agent groups")
        self._moving = [g for g, ents in self._landmarks.items() if any(e.movable for e in ents)]
        # agent groups whose every agent has a goal of its own (navigation): their states carry it
        landmark_ids = {id(landmark) for landmark in world.landmarks}
        self._goals = {a: [agent.goal for agent in agents] for a, agents in self._agents.items()
                       if all(id(getattr(agent, "goal", None)) in landmark_ids for agent in agents)}
        self._action_table = {a: self._actions_of(world, a, agents) for a, agents in self._agents.items()}
        sizes = {g: len(v) for g, v in (*self._agents.items(), *self._landmarks.items())}
        self.masks = resolve_masks(self._masks_arg, sum(sizes[a] for a in self._agents) * sum(sizes.values()))
        # groups whose entities leave the world (discovery: a covered target that does not respawn)
        self._vanishing = ("target",) if self.scenario_name == "discovery" and not env.scenario.targets_respawn else ()
        if self.scenario_name == "simple_tag":  # [P, Q] distance of an adversary-agent collision (VMAS's rule)
            radius = {a: torch.tensor([e.shape.radius for e in self._agents[a]], device=self.device)
                      for a in ("adversary", "agent")}
            self._catch_radius = radius["adversary"].unsqueeze(-1) + radius["agent"]
        obs = self.full_observation_spec_unbatched.clone()
        act = self.full_action_spec_unbatched.clone()
        for a, n in ((a, sizes[a]) for a in self._agents):
            obs[a, "state"] = Unbounded(shape=(n, 6 if a in self._goals else 4), dtype=torch.float32,
                                        device=self.device)
            if self.masks == "dense":
                obs[a, "obs_mask"] = Composite({g: Binary(shape=(n, m), dtype=torch.bool, device=self.device)
                                                for g, m in sizes.items()}, shape=(n,), device=self.device)
                obs[a, "comm_mask"] = Composite({a: Binary(shape=(n, n), dtype=torch.bool, device=self.device)},
                                                shape=(n,), device=self.device)
            act[a, "action"] = Categorical(C.N_ACTIONS, shape=(n,), dtype=torch.int64, device=self.device)
        for g in self._landmarks:
            d = 4 if g in self._moving else 2
            obs[g] = Composite(state=Unbounded(shape=(sizes[g], d), dtype=torch.float32, device=self.device),
                               shape=(sizes[g],), device=self.device)
            if self.masks == "none" and g in self._vanishing:
                obs[g, "alive"] = Binary(shape=(sizes[g],), dtype=torch.bool, device=self.device)
        obs["metrics"] = Composite({m: Unbounded(shape=(1,), device=self.device)
                                    for m in METRICS.get(self.scenario_name, ())}, device=self.device)
        flag = Categorical(2, shape=(1,), dtype=torch.bool, device=self.device)
        self.full_observation_spec_unbatched = obs
        self.full_action_spec_unbatched = act
        self.full_done_spec_unbatched = Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(),
                                                  device=self.device)

    def _actions_of(self, world, group: str, agents) -> torch.Tensor:
        """``[n_a, 5]`` VMAS flat action of each of our 5 actions, per agent of ``group`` (:func:`vmas_actions`)."""
        rows = []
        for agent in agents:
            dynamics = type(agent.dynamics).__name__
            nvec = list(agent.discrete_action_nvec) + ([world.dim_c] if not agent.silent and world.dim_c else [])
            if dynamics not in HOLONOMIC or any(n < 3 or n % 2 == 0 for n in nvec[:2]):
                raise ValueError(f"{self.scenario_name}: agent {agent.name!r} has {dynamics} dynamics with "
                                 f"discrete_action_nvec {agent.discrete_action_nvec}; our 5 actions need "
                                 f"holonomic forces on x and y with an odd number (>= 3) of choices each")
            rows.append(vmas_actions(nvec))
        return torch.tensor(rows, device=self.device)

    def neighbour_rule(self) -> RangeNeighbours:
        """The mask rule as neighbour lists (what a network reads when ``masks="none"``): every agent links the
        entities of every group within ``obs_range`` and its own group's agents within ``comm_range``; discovery
        without respawning targets also reads ``("target","alive")`` (written under ``masks="none"``)."""
        ranges = []
        for a in self._agents:
            ranges += [((a, "obs_mask", g), self.obs_range) for g in self.entity_groups]
            ranges.append(((a, "comm_mask", a), self.comm_range))
        return RangeNeighbours(tuple(ranges), alive=self._vanishing)

    @property
    def entity_groups(self) -> list[str]:
        """Every entity group: the agent groups, then the landmark ones (``target``; ``landmark``; ``goal``, ...)."""
        return [*self._agents, *self._landmarks]

    def state_scale(self) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        """``{group: (loc, scale)}`` mapping states to about [-1, 1]: the world's semidims and the agents'
        ``max_speed`` of the agents and movable entities (1 where VMAS sets none); an own goal's relative position
        by the world's sides."""
        world = self._env.world
        sx, sy = float(world.x_semidim or 1.0), float(world.y_semidim or 1.0)
        out = {}
        for g, ents in (*self._agents.items(), *self._landmarks.items()):
            if g in self._agents or g in self._moving:
                v = max(float(e.max_speed or 1.0) for e in ents)
                out[g] = (torch.zeros(4), torch.tensor([sx, sy, v, v]))
                if g in self._goals:
                    out[g] = (torch.zeros(6), torch.tensor([sx, sy, v, v, 2 * sx, 2 * sy]))
            else:
                out[g] = (torch.zeros(2), torch.tensor([sx, sy]))
        return out

    # ----------------------------------------------------------------------------------- reset, step
    def _reset(self, tensordict=None, **kwargs) -> TensorDict:
        out = super()._reset(tensordict, **kwargs)
        self._count[C.reset_mask(tensordict, self.batch_size, self.device)] = 0.0
        out.set("truncated", torch.zeros_like(out.get("done")))
        return self._add_layout(out)

    def _step(self, tensordict) -> TensorDict:
        actions = TensorDict({a: {"action": self._vmas_action(a, tensordict.get((a, "action")))} for a in self._agents},
                             batch_size=self.batch_size, device=self.device)
        out = super()._step(actions)
        if self.scenario_name in METRICS:
            self._count += self._events()
        terminated = out.get("done")
        truncated = (self._env.steps >= self.max_steps).unsqueeze(-1) & ~terminated
        out.update({"done": terminated | truncated, "terminated": terminated.clone(), "truncated": truncated})
        return self._add_layout(out)

    def _vmas_action(self, group: str, action: torch.Tensor) -> torch.Tensor:
        """Our actions ``[B, n_a]`` in 0..4 -> VMAS's flat discrete actions ``[B, n_a]``."""
        table = self._action_table[group]
        return table[torch.arange(table.shape[0], device=self.device), C.check_actions((group, "action"), action)]

    def _events(self) -> torch.Tensor:
        """``[B]`` this step's targets covered (discovery) or adversary–agent collisions (simple_tag)."""
        scenario = self._env.scenario
        if self.scenario_name == "discovery":
            return scenario.covered_targets.sum(-1).float()
        dist2 = C.squared_distance(self._positions(self._agents["adversary"]), self._positions(self._agents["agent"]))
        return (dist2 < self._catch_radius.square()).sum((-1, -2)).float()

    def _positions(self, entities) -> torch.Tensor:
        """``[B, n, 2]`` positions of ``entities``."""
        return torch.stack([e.state.pos for e in entities], dim=1)

    def _velocities(self, entities) -> torch.Tensor:
        """``[B, n, 2]`` velocities of ``entities``."""
        return torch.stack([e.state.vel for e in entities], dim=1)

    def _add_layout(self, out: TensorDict) -> TensorDict:
        """Write states, masks and metrics of every world into ``out`` (VMAS's outputs) and return it."""
        B = self.num_envs
        pos = {g: self._positions(ents) for g, ents in (*self._agents.items(), *self._landmarks.items())}
        visible = {g: torch.ones(B, p.shape[1], dtype=torch.bool, device=self.device) for g, p in pos.items()}
        for g in self._vanishing:  # discovery: covered, moved away
            visible[g] = ~self._env.scenario.all_time_covered_targets
        for a, agents in self._agents.items():
            n = len(agents)
            own_goal = [self._positions(self._goals[a]) - pos[a]] if a in self._goals else []
            out.set((a, "state"), torch.cat([pos[a], self._velocities(agents), *own_goal], dim=-1))
            if self.masks == "none":
                continue
            out.set((a, "obs_mask"), TensorDict(
                {g: (C.squared_distance(pos[a], p) < self.obs_range ** 2) & visible[g].unsqueeze(1)
                 for g, p in pos.items()}, batch_size=(B, n)))
            out.set((a, "comm_mask"), TensorDict({a: C.squared_distance(pos[a], pos[a]) < self.comm_range ** 2},
                                                 batch_size=(B, n)))
        for g, ents in self._landmarks.items():
            state = torch.cat([pos[g], self._velocities(ents)], -1) if g in self._moving else pos[g].clone()
            out.set(g, TensorDict({"state": state}, batch_size=(B, pos[g].shape[1])))
            if self.masks == "none" and g in self._vanishing:
                out.set((g, "alive"), visible[g].clone())
        metrics = {}
        if self.scenario_name == "discovery":
            metrics["covered"] = self._count / len(self._landmarks["target"])
        elif self.scenario_name == "simple_tag":
            metrics["catches"] = self._count / self._env.steps.clamp_min(1)
        out.set("metrics", TensorDict({m: v.unsqueeze(-1) for m, v in metrics.items()}, batch_size=(B,)))
        return out
