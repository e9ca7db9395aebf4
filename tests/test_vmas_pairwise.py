"""envs/vmas_pairwise.py: VMAS's pairwise passes as tensor ops, compared with VMAS's own on the same world states."""
import math

import pytest
import torch

pytest.importorskip("vmas")

from vmas.simulator.core import World  # noqa: E402
from vmas.simulator.sensors import Lidar  # noqa: E402

from torchrl_hgat.config import parse_overrides  # noqa: E402
from torchrl_hgat.envs import VmasEntityEnv  # noqa: E402
from torchrl_hgat.envs.vmas_pairwise import Collisions, resolve_pairwise  # noqa: E402

#: 12 agents and 10 targets in a 0.6 × 0.6 square: agents touch each other and the targets
CROWDED = dict(n_agents=12, n_targets=10, x_semidim=0.3, y_semidim=0.3, min_dist_between_entities=0.02,
               agent_collision_penalty=-0.3, use_agent_lidar=True)


def crowded(pairwise="vmas", steps=3, scenario="discovery", **kwargs):
    """A crowded world after ``steps`` random steps (so that agents move and overlap)."""
    kwargs = {**(CROWDED if scenario == "discovery" else {}), **kwargs}
    env = VmasEntityEnv(scenario, num_envs=4, seed=1, pairwise=pairwise, **kwargs)
    td = env.reset()
    torch.manual_seed(0)  # rand_action draws from torch's global generator
    for _ in range(steps):
        td = env.step_mdp(env.step(env.rand_action(td)))
    return env


def env_forces(world, apply) -> dict:
    """``{entity name: [B, 2]}`` the environment forces ``apply()`` adds to zeroed force accumulators."""
    world.forces_dict = {e: torch.zeros(world.batch_dim, 2) for e in world.entities}
    world.torques_dict = {e: torch.zeros(world.batch_dim, 1) for e in world.entities}
    apply()
    return {e.name: f.clone() for e, f in world.forces_dict.items()}


@pytest.mark.parametrize("scenario, kwargs", [
    ("discovery", {}),  # equal radii, fixed targets
    ("simple_tag", dict(num_adversaries=6, num_good_agents=4, num_landmarks=3)),  # three radii, fixed landmarks
])
def test_collision_forces_equal_vmas(scenario, kwargs):
    world = crowded(scenario=scenario, **kwargs)._env.world
    theirs = env_forces(world, lambda: World._apply_vectorized_enviornment_force(world))
    ours = env_forces(world, Collisions(world))
    scale = max(f.abs().max() for f in theirs.values())
    assert scale > 1  # bodies overlap: the forces are not all zero
    for name, force in theirs.items():
        torch.testing.assert_close(ours[name], force, rtol=0, atol=1e-5 * float(scale))


def test_every_lidar_equals_vmas():
    env = crowded(pairwise="vectorised")
    world = env._env.world
    hits = 0
    for slot in (0, 1):  # the targets' lidar and the agents' (use_agent_lidar), which skips the agent itself
        ours = [agent.sensors[slot].measure() for agent in world.agents]  # agent 0 first, as the env observes
        for agent, row in zip(world.agents, ours):
            theirs = Lidar.measure(agent.sensors[slot])
            torch.testing.assert_close(row, theirs, rtol=0, atol=1e-6)
            hits += int((theirs < agent.sensors[slot]._max_range).sum())
    assert hits > 20


@pytest.mark.parametrize("respawn", [False, True])
def test_discovery_reward_equals_vmas(respawn):
    env = crowded(pairwise="vectorised", targets_respawn=respawn)
    scenario, world = env._env.scenario, env._env.world
    saved = [t.state.pos.clone() for t in scenario._targets], scenario.all_time_covered_targets.clone()
    outcomes = []
    for reward in (lambda a: type(scenario).reward(scenario, a), scenario.reward):
        for target, pos in zip(scenario._targets, saved[0]):
            target.state.pos = pos.clone()
        scenario.all_time_covered_targets = saved[1].clone()
        torch.manual_seed(5)  # covered targets move to random places
        rewards = torch.stack([reward(a) for a in world.agents], 1)
        outcomes.append((rewards, torch.stack([a.collision_rew for a in world.agents], 1),
                         torch.stack([t.state.pos for t in scenario._targets], 1),
                         scenario.all_time_covered_targets.clone(), scenario.shared_covering_rew.clone()))
    (theirs, their_collisions, *their_rest), (ours, our_collisions, *our_rest) = outcomes
    assert their_collisions.lt(0).any()  # the penalty applies somewhere
    torch.testing.assert_close(ours, theirs)
    torch.testing.assert_close(our_collisions, their_collisions)
    for a, b in zip(our_rest, their_rest):
        assert torch.equal(a, b)


def test_the_env_follows_vmas_over_steps():
    """The same seed and actions in both modes: states, VMAS observations and rewards agree (the paths' float sums
    differ in order, which a crowded world amplifies over many steps; a few steps stay within 1e-4)."""
    kwargs = dict(CROWDED, x_semidim=0.6, y_semidim=0.6)
    keys = [("agent", "state"), ("agent", "observation"), ("agent", "reward"), ("target", "state"),
            ("metrics", "covered")]
    runs = []
    for pairwise in ("vmas", "vectorised"):
        env = VmasEntityEnv("discovery", num_envs=3, seed=3, pairwise=pairwise, **kwargs)
        assert env.pairwise == pairwise
        torch.manual_seed(0)
        td, gen, run = env.reset(), torch.Generator().manual_seed(0), []
        for t in range(5):
            td.set(("agent", "action"), torch.randint(0, 5, (3, 12), generator=gen))
            torch.manual_seed(100 + t)
            out = env.step(td)
            run.append([out.get(("next", *k)).clone() for k in keys])
            td = env.step_mdp(out)
        runs.append(run)
    for theirs, ours in zip(*runs):
        for a, b in zip(ours, theirs):
            torch.testing.assert_close(a, b, rtol=0, atol=1e-4)


def test_auto_vectorises_large_worlds_only():
    assert crowded(pairwise="auto", steps=0).pairwise == "vmas"  # 12 × 22 entries
    world = crowded(steps=0)._env.world
    assert resolve_pairwise("auto", world, 2**12) == "vmas"
    assert resolve_pairwise("auto", world, 2**12 + 1) == "vectorised"
    n = 42  # 42 × (42 + 59) entries > 2^12
    env = VmasEntityEnv("discovery", num_envs=1, seed=0, n_agents=n, n_targets=round(1.4 * n), targets_respawn=False,
                        x_semidim=math.sqrt(n / 5), y_semidim=math.sqrt(n / 5))
    assert env.pairwise == "vectorised" and env.masks == "dense"
    out = env.step(env.rand_action(env.reset()))
    assert out.get(("next", "agent", "state")).shape == (1, n, 4)


def test_bad_pairwise_arguments_raise_value_errors():
    with pytest.raises(ValueError, match=r"pairwise must be one of \('auto', 'vmas', 'vectorised'\), got 'fast'"):
        VmasEntityEnv("discovery", num_envs=1, pairwise="fast", n_agents=2, n_targets=2)
    with pytest.raises(ValueError, match=r"pairwise='vectorised' needs .*balance: entity .* is a (Line|Box)"):
        VmasEntityEnv("balance", num_envs=1, pairwise="vectorised")
    assert VmasEntityEnv("balance", num_envs=1, pairwise="auto").pairwise == "vmas"


def test_config_passes_pairwise():
    cfg = parse_overrides(["env=vmas", "env.n_agents=3", "env.n_targets=4", "env.pairwise=vectorised"])
    assert cfg.env.make(num_envs=1).pairwise == "vectorised"
