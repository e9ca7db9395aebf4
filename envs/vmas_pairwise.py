"""VMAS's pairwise passes as tensor ops over neighbour lists, for worlds of thousands of entities.

VMAS 1.5.2 steps a world with three passes that loop in Python over pairs of entities: the collision forces
(``World._apply_vectorized_enviornment_force`` checks every pair, ``E²/2`` calls per substep), each lidar
(``World.cast_rays`` walks every entity for every agent) and, in ``discovery``, the agents' collision penalty
(every agent against every other). At 1,000 agents and 1,400 targets that is millions of calls per step.
:func:`install` replaces the three on one VMAS env (its world, sensors and scenario objects, nothing global):

- collisions: the sphere–sphere pairs within the sum of their radii, found by
  :func:`~torchrl_hgat.envs.neighbours.radius_edges` (a cell list), their forces by VMAS's own
  ``World._get_constraint_forces`` on those pairs and summed per entity; only for worlds whose every colliding
  entity is a sphere with VMAS's default collision filter and that have no joints;
- lidars: every agent's rays at once against the spheres its sensor sees within range, by VMAS's own
  ``World._cast_rays_to_sphere``; only where every agent's sensor of a slot is a lidar with the same filter, range
  and angles and the filtered entities are spheres;
- discovery's reward: VMAS's rules with the per-agent loops replaced by tensors.

Each gives VMAS's values up to float rounding (sums in another order); tests/test_vmas_pairwise.py compares each with
VMAS's own pass on the same world states. The lidar rows are computed when the first agent measures (VMAS's env
observes its agents in order, as the scenario's reward assumes of its first agent).
"""
from __future__ import annotations

import inspect

import torch

from .neighbours import radius_edges


def _default_filters() -> set[int]:
    """ids of VMAS's default ``collision_filter`` lambdas (``Entity``, ``Agent``, ``Landmark``)."""
    from vmas.simulator.core import Agent, Entity, Landmark

    return {id(inspect.signature(c.__init__).parameters["collision_filter"].default) for c in (Entity, Agent, Landmark)}


def unsupported(world) -> str | None:
    """Why :func:`install` cannot replace this world's collision pass (None if it can)."""
    from vmas.simulator.core import Sphere

    if world._joints:
        return "it has joints"
    defaults = _default_filters()
    for e in world.entities:
        if e.collide and not isinstance(e.shape, Sphere):
            return f"entity {e.name!r} collides and is a {type(e.shape).__name__}, not a Sphere"
        if e.collide and id(e._collision_filter) not in defaults:
            return f"entity {e.name!r} has its own collision_filter"
    return None


def _pad(edges, batch: int, n: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Edges sorted by world and receiver -> ``[batch, n, K]`` sender index (0 where padded) and validity mask."""
    row = edges.world * n + edges.recv
    counts = torch.bincount(row, minlength=batch * n)
    k = int(counts.max()) if row.numel() else 0
    slot = torch.arange(row.numel(), device=row.device) - (torch.cumsum(counts, 0) - counts)[row]
    index = torch.zeros(batch * n, k, dtype=torch.long, device=row.device)
    valid = torch.zeros(batch * n, k, dtype=torch.bool, device=row.device)
    index[row, slot] = edges.send
    valid[row, slot] = True
    return index.view(batch, n, k), valid.view(batch, n, k)


class Collisions:
    """``world._apply_vectorized_enviornment_force`` over the colliding sphere pairs of a neighbour list."""

    def __init__(self, world):
        self.world = world
        self.entities = [e for e in world.entities if e.collide]
        device = world.device
        self.radius = torch.tensor([e.shape.radius for e in self.entities], device=device)
        self.mobile = torch.tensor([e.movable or e.rotatable for e in self.entities], device=device)
        self.movable = [i for i, e in enumerate(self.entities) if e.movable]
        # pairs are found a hair beyond the largest radius sum; VMAS's own cut (dist > dist_min) then applies
        self.reach = 2 * float(self.radius.max()) * (1 + 1e-5) if self.entities else 0.0

    def __call__(self) -> None:
        if len(self.entities) < 2:
            return
        world = self.world
        pos = torch.stack([e.state.pos for e in self.entities], dim=1)  # [B, E, 2]
        B, E = pos.shape[:2]
        edges = radius_edges(pos, pos, self.reach)
        pair = (edges.recv < edges.send) & (self.mobile[edges.recv] | self.mobile[edges.send])
        w, a, b = (x[pair] for x in edges)
        force_a, force_b = world._get_constraint_forces(pos[w, a], pos[w, b], dist_min=self.radius[a] + self.radius[b],
                                                         force_multiplier=world._collision_force)
        total = torch.zeros(B * E, 2, device=pos.device, dtype=force_a.dtype)
        total.index_add_(0, w * E + a, force_a).index_add_(0, w * E + b, force_b)
        total = total.view(B, E, 2)
        for i in self.movable:
            entity = self.entities[i]
            world.forces_dict[entity] = world.forces_dict[entity] + total[:, i]


class Lidars:
    """Every agent's lidar of one sensor slot at once; each sensor's ``measure`` returns its agent's row."""

    def __init__(self, world, slot: int):
        self.world, self.agents = world, world.agents
        sensors = [agent.sensors[slot] for agent in self.agents]
        first = sensors[0]
        self.sensors, self.max_range = sensors, first._max_range
        self.angles = first._angles  # [B, R]
        self.targets = [e for e in world.entities if first.entity_filter(e)]
        device = world.device
        self.radius = torch.tensor([e.shape.radius for e in self.targets], device=device)
        self.rows = None
        for i, sensor in enumerate(sensors):
            sensor.measure = lambda vectorized=True, i=i: self.measure(i)

    @staticmethod
    def supported(world, slot: int) -> bool:
        """Whether every agent's sensor ``slot`` is a lidar with the first one's filter, range and angles and the
        entities it sees are spheres."""
        from vmas.simulator.core import Sphere
        from vmas.simulator.sensors import Lidar

        sensors = [agent.sensors[slot] for agent in world.agents]
        first = sensors[0]
        if not all(type(s) is Lidar for s in sensors):
            return False
        if any(s.entity_filter is not first.entity_filter or s._max_range != first._max_range
               or not torch.equal(s._angles, first._angles) for s in sensors):
            return False
        return all(isinstance(e.shape, Sphere) for e in world.entities if first.entity_filter(e))

    def measure(self, i: int) -> torch.Tensor:
        """``[B, R]`` agent i's lidar (all agents' computed when agent 0 measures, as VMAS's env observes in order)."""
        if i == 0 or self.rows is None:
            self.rows = self._all()
            for sensor, row in zip(self.sensors, self.rows.unbind(1)):
                sensor._last_measurement = row
        return self.rows[:, i]

    def _all(self) -> torch.Tensor:
        """``[B, N, R]`` every agent's lidar distances (VMAS's ``cast_rays`` to the spheres it sees)."""
        world = self.world
        origin = torch.stack([a.state.pos for a in self.agents], dim=1)  # [B, N, 2]
        directions = self.angles.unsqueeze(1) + torch.stack([a.state.rot for a in self.agents], dim=1)  # [B, N, R]
        B, N, R = directions.shape
        rows = torch.full((B, N, R), self.max_range, device=origin.device, dtype=origin.dtype)
        if not self.targets:
            return rows
        pos = torch.stack([e.state.pos for e in self.targets], dim=1)  # [B, T, 2]
        # a sphere can be hit within range only if its centre is closer than range + radius; the agent's own sphere
        # (a filter that sees agents) is never hit: its centre is the rays' origin, not in front of it (VMAS's rule)
        edges = radius_edges(origin, pos, self.max_range + float(self.radius.max()) * (1 + 1e-5))
        index, valid = _pad(edges, B, N)
        if index.shape[-1] == 0:
            return rows
        worlds = torch.arange(B, device=origin.device).view(B, 1, 1)
        dist = world._cast_rays_to_sphere(pos[worlds, index], self.radius[index], origin, directions,
                                          self.max_range)  # [B, N, K, R]
        dist = torch.where(valid.unsqueeze(-1), dist, self.max_range)
        return torch.minimum(rows, dist.amin(-2))


class DiscoveryReward:
    """VMAS discovery's ``Scenario.reward`` with its per-agent loops as tensor ops; the same state updates."""

    def __init__(self, scenario, world):
        self.scenario = scenario
        self.radius = torch.tensor([a.shape.radius for a in world.agents], device=world.device)

    def __call__(self, agent) -> torch.Tensor:
        scenario, radius = self.scenario, self.radius
        world = scenario.world
        agents = world.agents
        if agent is agents[0]:
            scenario.time_rew = torch.full((world.batch_dim,), scenario.time_penalty, device=world.device)
            scenario.agents_pos = torch.stack([a.state.pos for a in agents], dim=1)
            scenario.targets_pos = torch.stack([t.state.pos for t in scenario._targets], dim=1)
            scenario.agents_targets_dists = torch.cdist(scenario.agents_pos, scenario.targets_pos)
            within = scenario.agents_targets_dists < scenario._covering_range  # [B, N, T]
            scenario.agents_per_target = within.int().sum(1)
            scenario.covered_targets = scenario.agents_per_target >= scenario._agents_per_target
            covering = (within * scenario.covered_targets.unsqueeze(1)).sum(-1) * scenario.covering_rew_coeff  # [B, N]
            shared = covering.sum(-1).to(scenario.shared_covering_rew.dtype)
            shared[shared != 0] /= 2
            scenario.shared_covering_rew[:] = shared
            # VMAS: agent.collision_rew += penalty for each other agent closer (surface to surface) than the minimum
            reach = 2 * float(radius.max()) + scenario.min_collision_distance
            edges = radius_edges(scenario.agents_pos, scenario.agents_pos, reach * (1 + 1e-5))
            edges = edges.keep(edges.recv != edges.send)
            w, i, j = edges
            gap = torch.linalg.vector_norm(scenario.agents_pos[w, j] - scenario.agents_pos[w, i], dim=-1)
            gap = gap - radius[j] - radius[i]
            close = torch.zeros(world.batch_dim, len(agents), device=world.device)
            close.index_put_((w, i), (gap < scenario.min_collision_distance).float(), accumulate=True)
            collision = close * scenario.agent_collision_penalty
            for n, a in enumerate(agents):
                a.covering_reward[:] = covering[:, n]
                a.collision_rew[:] = collision[:, n]
        if agent is agents[-1]:
            if scenario.targets_respawn:  # VMAS's own (a loop over the targets)
                occupied_agents = [scenario.agents_pos]
                for i, target in enumerate(scenario._targets):
                    occupied = torch.cat(occupied_agents + [o.state.pos.unsqueeze(1) for o in scenario._targets
                                                            if o is not target], dim=1)
                    pos = _find_random_pos(scenario, occupied)
                    target.state.pos[scenario.covered_targets[:, i]] = pos[scenario.covered_targets[:, i]].squeeze(1)
            else:
                scenario.all_time_covered_targets += scenario.covered_targets
                for i, target in enumerate(scenario._targets):
                    target.state.pos[scenario.covered_targets[:, i]] = scenario.get_outside_pos(None)[
                        scenario.covered_targets[:, i]]
        covering_rew = agent.covering_reward if not scenario.shared_reward else scenario.shared_covering_rew
        return agent.collision_rew + covering_rew + scenario.time_rew


def _find_random_pos(scenario, occupied: torch.Tensor) -> torch.Tensor:
    """VMAS's ``find_random_pos_for_entity`` as discovery's reward calls it."""
    from vmas.simulator.utils import ScenarioUtils

    world = scenario.world
    return ScenarioUtils.find_random_pos_for_entity(
        occupied, env_index=None, world=world, min_dist_between_entities=scenario._min_dist_between_entities,
        x_bounds=(-world.x_semidim, world.x_semidim), y_bounds=(-world.y_semidim, world.y_semidim))


def install(world, scenario, scenario_name: str) -> None:
    """Replace the pairwise passes of a VMAS ``world`` and its ``scenario`` object in place (before the env's first
    reset); ``ValueError`` (naming the reason) if the world's collisions are not all between spheres with VMAS's
    default filter, or it has joints."""
    why = unsupported(world)
    if why is not None:
        raise ValueError(f"pairwise='vectorised' needs a world of colliding spheres without joints: "
                         f"{scenario_name}: {why}")
    world._apply_vectorized_enviornment_force = Collisions(world)
    slots = min((len(agent.sensors) for agent in world.agents), default=0)
    for slot in range(slots):
        if Lidars.supported(world, slot):
            Lidars(world, slot)
    if scenario_name == "discovery":
        scenario.reward = DiscoveryReward(scenario, world)


#: agents × entities of a world above which ``pairwise="auto"`` vectorises (below: VMAS's usual sizes, its own passes).
AUTO_VECTORISED_MIN = 2**12
PAIRWISE_MODES = ("auto", "vmas", "vectorised")


def resolve_pairwise(pairwise: str, world, entries: int) -> str:
    """``"vmas"`` or ``"vectorised"``: ``"auto"`` vectorises a world :func:`install` supports whose agents ×
    entities exceed :data:`AUTO_VECTORISED_MIN`; ``ValueError`` naming ``pairwise`` for other values."""
    if pairwise not in PAIRWISE_MODES:
        raise ValueError(f"pairwise must be one of {PAIRWISE_MODES}, got {pairwise!r}")
    if pairwise == "auto":
        return "vectorised" if entries > AUTO_VECTORISED_MIN and unsupported(world) is None else "vmas"
    return pairwise


__all__ = ["AUTO_VECTORISED_MIN", "PAIRWISE_MODES", "install", "resolve_pairwise", "unsupported"]
