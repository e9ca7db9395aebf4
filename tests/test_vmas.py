"""VmasEntityEnv: VMAS discovery and simple_tag in the layout of docs/contract.md, checked against VMAS itself."""
import json
import re

import pytest
import torch

pytest.importorskip("vmas")

from tensordict import TensorDict  # noqa: E402
from torchrl.envs import TransformedEnv  # noqa: E402
from torchrl.envs.libs.vmas import VmasEnv  # noqa: E402
from torchrl.envs.utils import check_env_specs, step_mdp  # noqa: E402

from torchrl_hgat.cli import main as cli_main  # noqa: E402
from torchrl_hgat.config import ConfigError, parse_overrides  # noqa: E402
from torchrl_hgat.envs import VmasEntityEnv  # noqa: E402
from torchrl_hgat.envs.vmas import VMAS_ACTIONS, scenario_names, vmas_actions  # noqa: E402
from torchrl_hgat.modules import HGATActor, HGATQNet, make_recurrent_transform  # noqa: E402

DISCOVERY = dict(n_agents=3, n_targets=7, targets_respawn=False)
TAG = dict(num_adversaries=5, num_good_agents=3, num_landmarks=1)


def world_positions(env):
    """``{group: [B, n, 2]}`` read from VMAS's entities, and the agent groups' velocities."""
    world = env._env.world
    agents = {a: [e for e in world.agents if e.name in names] for a, names in env.group_map.items()}
    statics = {}
    for landmark in world.landmarks:
        statics.setdefault("target" if landmark.name.startswith("target") else "landmark", []).append(landmark)
    pos = {g: torch.stack([e.state.pos for e in ents], 1) for g, ents in (*agents.items(), *statics.items())}
    vel = {a: torch.stack([e.state.vel for e in ents], 1) for a, ents in agents.items()}
    return pos, vel


@pytest.mark.parametrize("scenario, kwargs, groups, sizes", [
    ("discovery", DISCOVERY, {"agent": ["agent", "target"]}, {"agent": 3, "target": 7}),
    ("simple_tag", TAG, {"adversary": ["adversary", "agent", "landmark"], "agent": ["adversary", "agent", "landmark"]},
     {"adversary": 5, "agent": 3, "landmark": 1}),
])
def test_specs_keys_and_shapes(scenario, kwargs, groups, sizes):
    env = VmasEntityEnv(scenario, num_envs=5, seed=0, max_steps=6, **kwargs)
    check_env_specs(env)
    assert list(env.group_map) == list(groups) and env.entity_groups == list(sizes)
    assert {a: len(v) for a, v in env.group_map.items()} == {a: sizes[a] for a in groups}
    td = env.rollout(8, break_when_any_done=False)  # crosses a truncation and VMAS's reset
    nxt = td["next"]
    for a, obs_groups in groups.items():
        n = sizes[a]
        assert nxt[a, "state"].shape == (5, 8, n, 4)
        assert list(nxt[a, "obs_mask"].keys()) == obs_groups
        for g in obs_groups:
            assert nxt[a, "obs_mask", g].dtype == torch.bool and nxt[a, "obs_mask", g].shape == (5, 8, n, sizes[g])
        assert list(nxt[a, "comm_mask"].keys()) == [a] and nxt[a, "comm_mask", a].shape == (5, 8, n, n)
        assert nxt[a, "reward"].shape == (5, 8, n, 1)
        assert nxt[a, "observation"].shape[:3] == (5, 8, n)  # VMAS's own observation is kept
        assert env.full_action_spec[a, "action"].space.n == 5
        eye = torch.eye(n, dtype=torch.bool)
        assert bool((nxt[a, "obs_mask", a] & eye).sum((-1, -2)).eq(n).all())  # self-loops
        assert bool((nxt[a, "comm_mask", a] & eye).sum((-1, -2)).eq(n).all())
    static = [g for g in sizes if g not in groups]
    assert all(nxt[g, "state"].shape == (5, 8, sizes[g], 2) for g in static)
    assert nxt["truncated"][:, 5].all() and not nxt["truncated"][:, :5].any() and nxt["done"][:, 5].all()
    metric = "covered" if scenario == "discovery" else "catches"
    assert list(nxt["metrics"].keys()) == [metric] and nxt["metrics", metric].shape == (5, 8, 1)
    assert bool((td["metrics", metric][:, 0] == 0).all())  # 0 at reset


@pytest.mark.parametrize("scenario, kwargs", [("discovery", DISCOVERY), ("simple_tag", TAG)])
def test_states_and_masks_follow_vmas_positions(scenario, kwargs):
    obs_range, comm_range = 0.6, 0.9
    env = VmasEntityEnv(scenario, num_envs=6, seed=1, obs_range=obs_range, comm_range=comm_range, **kwargs)
    td, seen = env.reset(), []
    for _ in range(6):  # the reset, then 5 steps; td holds the observation of the current world
        pos, vel = world_positions(env)
        for a in env.group_map:
            assert torch.equal(td[a, "state"], torch.cat([pos[a], vel[a]], -1))
            for g, p in pos.items():
                expected = torch.cdist(pos[a], p) < obs_range
                if g == "target":
                    expected &= ~env._env.scenario.all_time_covered_targets.unsqueeze(1)
                assert torch.equal(td[a, "obs_mask", g], expected), (a, g)
                seen.append(expected.float().mean())
            assert torch.equal(td[a, "comm_mask", a], torch.cdist(pos[a], pos[a]) < comm_range)
        for g in pos:
            if g not in env.group_map:
                assert torch.equal(td[g, "state"], pos[g])
        td = step_mdp(env.rand_step(td))
    assert 0.1 < torch.stack(seen).mean() < 0.9  # the range splits the entities

def test_default_ranges_are_the_scenarios():
    discovery = VmasEntityEnv("discovery", num_envs=2, seed=0, n_agents=3, lidar_range=0.45)
    assert (discovery.obs_range, discovery.comm_range) == (0.45, 0.45)  # the lidar range (VMAS's comms range)
    tag = VmasEntityEnv("simple_tag", num_envs=2, seed=0, **TAG)
    assert tag.obs_range == tag.comm_range == float("inf")
    out = tag.reset()
    assert all(bool(out[a, "obs_mask", g].all()) for a in tag.group_map for g in ("adversary", "agent", "landmark"))


def test_a_covered_target_leaves_and_is_never_observed_again():
    env = VmasEntityEnv("discovery", num_envs=2, seed=0, n_agents=3, n_targets=5, targets_respawn=False,
                        obs_range=float("inf"))  # a target that left is unobserved at any range
    td = env.reset()
    world = env._env.world
    target = world.landmarks[0].state.pos[0].clone()
    world.agents[0].set_pos(target + torch.tensor([0.12, 0.0]), batch_index=0)  # VMAS: 2 agents cover a target
    world.agents[1].set_pos(target - torch.tensor([0.12, 0.0]), batch_index=0)
    td["agent", "action"] = torch.full((2, 3), 4)
    for step in range(3):
        td = env.step(td)
        out = td["next"]
        seen = out["agent", "obs_mask", "target"]
        assert not seen[0, :, 0].any() and seen[0, :, 1:].all() and seen[1].all()
        assert out["target", "state"][0, 0, 0] < -9  # where VMAS moved it
        assert torch.equal(out["metrics", "covered"], torch.tensor([[0.2], [0.0]]))
        if step == 0:
            assert torch.equal(out["agent", "reward"].squeeze(-1), torch.tensor([[1.0, 1.0, 0.0], [0.0, 0.0, 0.0]]))
        td = step_mdp(td)


def test_respawning_targets_stay_observable():
    env = VmasEntityEnv("discovery", num_envs=2, seed=0, n_agents=3, n_targets=5, targets_respawn=True, obs_range=10.0)
    td = env.reset()
    world = env._env.world
    target = world.landmarks[0].state.pos[0].clone()
    world.agents[0].set_pos(target + torch.tensor([0.12, 0.0]), batch_index=0)
    world.agents[1].set_pos(target - torch.tensor([0.12, 0.0]), batch_index=0)
    td["agent", "action"] = torch.full((2, 3), 4)
    out = env.step(td)["next"]
    assert out["agent", "obs_mask", "target"].all()
    assert out["target", "state"][0, 0].abs().max() <= 1 and not torch.equal(out["target", "state"][0, 0], target)
    assert torch.equal(out["metrics", "covered"], torch.tensor([[0.2], [0.0]]))


@pytest.mark.parametrize("scenario, kwargs", [
    ("discovery", dict(n_agents=5, n_targets=7, agents_per_target=1, covering_range=0.4)),
    ("simple_tag", dict(TAG, adversaries_share_rew=False)),
])
def test_rewards_and_observations_equal_vmas_for_the_same_seed_and_actions(scenario, kwargs):
    steps, B = 40, 4
    ours = VmasEntityEnv(scenario, num_envs=B, seed=7, max_steps=1000, **kwargs)
    gen = torch.Generator().manual_seed(0)
    actions = [{a: torch.randint(0, 5, (B, len(n)), generator=gen) for a, n in ours.group_map.items()}
               for _ in range(steps)]
    ours_out, td = [], ours.reset()
    for act in actions:
        for a, x in act.items():
            td[a, "action"] = x
        td = ours.step(td)
        ours_out.append(td["next"].clone())
        td = step_mdp(td)
    plain = VmasEnv(scenario, num_envs=B, continuous_actions=False, seed=7, group_map=ours.group_map, **kwargs)
    mapping = torch.tensor(VMAS_ACTIONS)
    td = plain.reset()
    for act, mine in zip(actions, ours_out):
        for a, x in act.items():
            td[a, "action"] = mapping[x]
        td = plain.step(td)
        for a in ours.group_map:
            assert torch.equal(mine[a, "reward"], td["next", a, "reward"])
            assert torch.equal(mine[a, "observation"], td["next", a, "observation"])
        td = step_mdp(td)
    rewards = torch.stack([o[a, "reward"] for o in ours_out for a in ["adversary" if scenario == "simple_tag" else "agent"]])
    assert bool((rewards > 0).any())  # the comparison covered rewarded steps
    if scenario == "simple_tag":  # unshaped, unshared: an adversary gets +10 per good agent it touches
        total = torch.stack([o["adversary", "reward"].sum((-1, -2)) for o in ours_out]).sum(0) / 10
        assert torch.allclose(ours_out[-1]["metrics", "catches"].squeeze(-1), total / steps)


def test_actions_map_to_vmas_forces():
    env = VmasEntityEnv("discovery", num_envs=1, seed=0, n_agents=5, n_targets=1)
    td = env.reset()
    td["agent", "action"] = torch.tensor([[0, 1, 2, 3, 4]])
    velocity = env.step(td)["next", "agent", "state"][0, :, 2:]
    assert torch.equal(velocity.sign(), torch.tensor([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [0.0, 0.0]]))
    for bad, match in ((torch.tensor([[0, 1, 2, 3, 5]]), r"must be in 0\.\.4, got \[5\]"),
                       (torch.zeros(1, 5), "must hold integers")):
        td["agent", "action"] = bad
        with pytest.raises(ValueError, match=match):
            env.step(td)


def test_bad_arguments_raise_value_errors():
    names = scenario_names()
    assert {"balance", "navigation", "transport", "discovery", "simple_tag", "simple_spread"} <= set(names)
    with pytest.raises(ValueError, match=re.escape(f"scenario must be one of {names}, got 'volcano'")):
        VmasEntityEnv("volcano")
    with pytest.raises(ValueError, match="obs_range must be a number > 0, got -1"):
        VmasEntityEnv("discovery", obs_range=-1)
    with pytest.raises(ValueError, match="max_steps must be an int >= 1, got 0"):
        VmasEntityEnv("discovery", max_steps=0)
    with pytest.raises(ConfigError, match=re.escape(f"env.scenario must be one of {names}, got 'volcano'")) as err:
        parse_overrides(["env=vmas", "env.scenario=volcano"])
    assert "\n" not in str(err.value)


def test_config_maps_its_fields_onto_the_scenarios():
    cfg = parse_overrides(["env=vmas", "env.n_agents=3", "env.n_targets=5", "env.max_steps=9"]).env
    env = cfg.make(num_envs=2, seed=0)
    assert {a: len(n) for a, n in env.group_map.items()} == {"agent": 3} and env.episode_length == 9
    assert env.full_observation_spec["target", "state"].shape == (2, 5, 2) and env.obs_range == 0.35
    cfg = parse_overrides(["env=vmas", "env.scenario=simple_tag", "env.num_adversaries=3", "env.num_good=1",
                           "env.n_landmarks=3", "env.obs_range=0.5", "env.comm_range=0.7"]).env
    env = cfg.make(num_envs=2, seed=0)
    assert {a: len(n) for a, n in env.group_map.items()} == {"adversary": 3, "agent": 1}
    assert env.full_observation_spec["landmark", "state"].shape == (2, 3, 2)
    assert (env.obs_range, env.comm_range) == (0.5, 0.7)


@pytest.mark.parametrize("scenario, kwargs, other", [
    ("discovery", DISCOVERY, dict(n_agents=6, n_targets=4)),
    ("simple_tag", TAG, dict(num_adversaries=2, num_good_agents=4, num_landmarks=3)),
    ("balance", dict(n_agents=3), dict(n_agents=5)),
    ("navigation", dict(n_agents=3), dict(n_agents=5)),
    ("transport", dict(n_agents=3, n_packages=2), dict(n_agents=4, n_packages=1)),
])
def test_hgat_networks_build_from_the_env_and_transfer(scenario, kwargs, other):
    base = VmasEntityEnv(scenario, num_envs=3, seed=0, **kwargs)
    nets = [cls.from_env(base, group=a, hidden=16, heads=2, normalize_states=True, hidden_key=key)
            for a in base.group_map for cls, key in ((HGATQNet, "hidden"), (HGATActor, "actor_hidden"))]
    for env in (base, VmasEntityEnv(scenario, num_envs=3, seed=0, **other)):
        env = TransformedEnv(env, make_recurrent_transform(env, *nets))
        td = env.reset()
        for _ in range(2):
            for net in nets:
                net(td)
                out = td[net.group, net.out_name]
                assert out.shape == (3, len(env.group_map[net.group]), 5) and bool(out.isfinite().all())
                td[net.group, "action"] = out.argmax(-1)
            td = step_mdp(env.step(td))


@pytest.mark.parametrize("algo, scenario, sizes, other", [
    ("hgat_vb", "discovery", ["env.n_agents=3"], ["env.n_agents=5"]),
    ("hgat_ac", "simple_tag", ["env.num_adversaries=3", "env.num_good=1"], ["env.num_adversaries=5", "env.num_good=2"]),
])
@pytest.mark.slow
def test_cli_trains_on_vmas_and_evaluates_at_another_size(tmp_path, algo, scenario, sizes, other):
    out_dir = tmp_path / "run"
    assert cli_main(["train", f"algo={algo}", "env=vmas", f"env.scenario={scenario}", *sizes, "env.num_envs=4",
                     "env.max_steps=20", "training.total_frames=160", "training.frames_per_batch=80",
                     "training.warmup_frames=80", "training.updates_per_batch=1", "training.batch_size=16",
                     "training.eval_episodes=0", "training.progress=false", "training.logger=none",
                     "model.hidden=16", "model.dtype=fp32", f"training.out_dir={out_dir}"]) == 0
    assert (out_dir / "checkpoint.pt").exists()
    result = tmp_path / "eval.json"
    assert cli_main(["evaluate", "--checkpoint", str(out_dir / "checkpoint.pt"), "--episodes", "3", "--chunk", "3",
                     "--out", str(result), *other]) == 0
    data = json.loads(result.read_text())
    metric = "covered" if scenario == "discovery" else "catches"
    assert list(data["metrics"]) == [metric] and data["metrics"][metric]["n"] == 3
    assert all(data["env"][k] == int(v) for k, v in (o.removeprefix("env.").split("=") for o in other))


# --------------------------------------------------------------------- any scenario: balance, navigation, transport
#: scenario -> (kwargs, agents, {landmark group: VMAS names in world order}, movable groups, VMAS info keys)
LAYOUTS = {
    "balance": (dict(n_agents=3), 3, {"goal": ["goal"], "package": ["package"], "line": ["line"], "floor": ["floor"]},
                {"package", "line"}, ["pos_rew", "ground_rew"]),
    "navigation": (dict(n_agents=3), 3, {"goal": ["goal 0", "goal 1", "goal 2"]}, set(),
                   ["pos_rew", "final_rew", "agent_collisions"]),
    "transport": (dict(n_agents=3, n_packages=2, package_mass=5), 3, {"goal": ["goal"],
                                                                       "package": ["package 0", "package 1"]},
                  {"package"}, []),
}


def test_navigation_agents_state_holds_their_own_goal():
    """Goals placed by hand: agent i's last two state entries are its own goal minus its position, not another's."""
    env = VmasEntityEnv("navigation", num_envs=2, seed=0, n_agents=3)
    env.reset()
    world = env._env.world
    for i, agent in enumerate(world.agents):
        agent.set_pos(torch.tensor([0.1 * i, 0.0]), batch_index=None)
        agent.goal.set_pos(torch.tensor([0.1 * i + 0.5, -0.2 * (i + 1)]), batch_index=None)
    td = env._add_layout(TensorDict({}, batch_size=env.batch_size))
    expected = torch.tensor([[0.5, -0.2], [0.5, -0.4], [0.5, -0.6]]).expand(2, 3, 2)
    torch.testing.assert_close(td["agent", "state"][..., 4:], expected)
    torch.testing.assert_close(td["agent", "state"][..., :2], torch.tensor([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]).expand(2, 3, 2))
    assert env.state_scale()["agent"][1].shape == (6,)


def push_a_package(world):
    """transport: agent_0 just left of package 0 in every world, so that its +x (action 0) moves the package."""
    package = next(e for e in world.landmarks if e.name == "package 0")
    world.agents[0].set_pos(package.state.pos - torch.tensor([0.12, 0.0]), batch_index=None)


def landmarks_by_group(env, names):
    """``{group: [VMAS landmark, ...]}`` of the world, picked by the names ``{group: [name, ...]}``."""
    by_name = {e.name: e for e in env._env.world.landmarks}
    return {g: [by_name[n] for n in ns] for g, ns in names.items()}


@pytest.mark.parametrize("scenario", list(LAYOUTS))
def test_entity_groups_are_the_vmas_worlds_entities(scenario):
    kwargs, n_agents, names, moving, info = LAYOUTS[scenario]
    env = VmasEntityEnv(scenario, num_envs=3, seed=0, max_steps=5, **kwargs)
    check_env_specs(env)
    world = env._env.world
    assert [e.name for ns in names.values() for e in landmarks_by_group(env, {0: ns})[0]] == \
        [e.name for e in world.landmarks]  # every landmark of the world, in its order
    assert env.group_map == {"agent": [f"agent_{i}" for i in range(n_agents)]}
    assert [e.name for e in world.agents] == env.group_map["agent"]
    assert env.entity_groups == ["agent", *names]
    spec = env.full_observation_spec
    own_goal = scenario == "navigation"  # every agent has a goal of its own: the state holds it
    assert spec["agent", "state"].shape == (3, n_agents, 6 if own_goal else 4)
    for g, ns in names.items():
        assert spec[g, "state"].shape == (3, len(ns), 4 if g in moving else 2)
        assert spec["agent", "obs_mask", g].shape == (3, n_agents, len(ns))
    assert list(spec["agent", "obs_mask"].keys()) == env.entity_groups
    assert list(spec["agent", "comm_mask"].keys()) == ["agent"]
    assert env.obs_range == env.comm_range == float("inf")  # observes everything by default
    td = env.rollout(7, break_when_any_done=False)  # crosses the truncation at 5
    assert all(bool(td["next", "agent", "obs_mask", g].all()) for g in env.entity_groups)
    assert bool(td["next", "agent", "comm_mask", "agent"].all())
    assert list(td["next", "metrics"].keys()) == [] and td["next", "truncated"][:, 4].all()
    assert list(td["next", "agent"].get("info", TensorDict()).keys()) == info  # VMAS's info, as it reports it
    scale = env.state_scale()
    assert list(scale) == env.entity_groups
    assert all(scale[g][1].shape == (6 if own_goal and g == "agent" else 4 if g in moving or g == "agent" else 2,)
               for g in scale)


@pytest.mark.parametrize("scenario", list(LAYOUTS))
def test_any_scenarios_states_and_masks_follow_vmas_positions(scenario):
    kwargs, n, names, moving, _ = LAYOUTS[scenario]
    obs_range, comm_range = 0.5, 0.8
    env = VmasEntityEnv(scenario, num_envs=6, seed=3, obs_range=obs_range, comm_range=comm_range, max_steps=1000,
                        **kwargs)
    seen, moved = [], []

    def check(td):
        agents = env._env.world.agents
        pos = {"agent": torch.stack([e.state.pos for e in agents], 1)}
        vel = {"agent": torch.stack([e.state.vel for e in agents], 1)}
        for g, ents in landmarks_by_group(env, names).items():
            pos[g] = torch.stack([e.state.pos for e in ents], 1)
            vel[g] = torch.stack([e.state.vel for e in ents], 1)
        own_goal = [torch.stack([e.goal.state.pos for e in agents], 1) - pos["agent"]] if scenario == "navigation" else []
        assert torch.equal(td["agent", "state"], torch.cat([pos["agent"], vel["agent"], *own_goal], -1))
        for g in names:
            assert torch.equal(td[g, "state"], torch.cat([pos[g], vel[g]], -1) if g in moving else pos[g])
            moved.extend([vel[g].abs().sum()] if g in moving else [])
        for g, p in pos.items():
            d = (pos["agent"].unsqueeze(2) - p.unsqueeze(1)).square().sum(-1).sqrt()  # [B, n_agent, n_g]
            assert torch.equal(td["agent", "obs_mask", g], d < obs_range), g
            seen.append((d < obs_range).float().mean())
        d = (pos["agent"].unsqueeze(2) - pos["agent"].unsqueeze(1)).square().sum(-1).sqrt()
        assert torch.equal(td["agent", "comm_mask", "agent"], d < comm_range)

    td = env.reset()
    check(td)
    pushes = scenario == "transport"  # agent_0 pushes package 0 (+x), which then moves
    if pushes:
        push_a_package(env._env.world)
    gen = torch.Generator().manual_seed(1)
    for _ in range(5):  # 5 seeded steps
        td["agent", "action"] = torch.randint(0, 5, (6, n), generator=gen)
        td["agent", "action"][:, 0] = 0 if pushes else td["agent", "action"][:, 0]
        td = step_mdp(env.step(td))
        check(td)
    assert 0.05 < torch.stack(seen).mean() < 0.95  # the range splits the entities
    assert not moving or torch.stack(moved).sum() > 0  # the movable entities' velocities were compared moving


@pytest.mark.parametrize("scenario", list(LAYOUTS))
def test_any_scenarios_rewards_and_observations_equal_vmas(scenario):
    kwargs = LAYOUTS[scenario][0]
    steps, B = 30, 4
    ours = VmasEntityEnv(scenario, num_envs=B, seed=7, max_steps=1000, **kwargs)
    gen = torch.Generator().manual_seed(0)
    actions = [torch.randint(0, 5, (B, kwargs["n_agents"]), generator=gen) for _ in range(steps)]
    pushes = scenario == "transport"  # agent_0 pushes package 0 (+x): a reward for the package's progress
    for act in actions:
        act[:, 0] = 0 if pushes else act[:, 0]
    td = ours.reset()
    if pushes:
        push_a_package(ours._env.world)
    ours_out = [td.select(("agent", "observation")).clone()]
    for act in actions:  # ours first: VMAS seeds torch's global RNG when an env is built
        td["agent", "action"] = act
        td = ours.step(td)
        ours_out.append(td["next"].clone())
        td = step_mdp(td)
    plain = VmasEnv(scenario, num_envs=B, continuous_actions=False, seed=7, group_map=ours.group_map, **kwargs)
    mapping = torch.tensor(VMAS_ACTIONS)
    ref = plain.reset()
    assert torch.equal(ours_out[0]["agent", "observation"], ref["agent", "observation"])
    if pushes:
        push_a_package(plain._env.world)
    for act, mine in zip(actions, ours_out[1:]):
        ref["agent", "action"] = mapping[act]
        ref = plain.step(ref)
        assert torch.equal(mine["agent", "reward"], ref["next", "agent", "reward"])
        assert torch.equal(mine["agent", "observation"], ref["next", "agent", "observation"])
        assert torch.equal(mine["terminated"], ref["next", "done"])
        ref = step_mdp(ref)
    assert bool(torch.stack([o["agent", "reward"] for o in ours_out[1:]]).ne(0).any())  # rewarded steps compared


def test_vmas_actions_of_other_action_sets():
    assert VMAS_ACTIONS == (6, 3, 2, 1, 0) == vmas_actions((3, 3))
    assert vmas_actions((3, 3, 3)) == (18, 9, 6, 3, 0)  # + rotation, kept at 0
    assert vmas_actions((3, 3, 10)) == (60, 30, 20, 10, 0)  # + a communication symbol, kept at 0
    assert vmas_actions((5, 5)) == (20, 5, 4, 1, 0)  # n - 1 is +u, 1 is -u
    env = VmasEntityEnv("simple_reference", num_envs=1, seed=0)  # speaking agents: 9 * dim_c = 90 VMAS actions
    td = env.reset()
    td["agent", "action"] = torch.tensor([[0, 3]])
    velocity = env.step(td)["next", "agent", "state"][0, :, 2:]
    assert torch.equal(velocity.sign(), torch.tensor([[1.0, 0.0], [0.0, -1.0]]))
    with pytest.raises(ValueError, match="diff_drive: agent 'diff_drive_0' has DiffDrive dynamics"):
        VmasEntityEnv("diff_drive", num_envs=1)


def test_config_passes_scenario_kwargs():
    cfg = parse_overrides(["env=vmas", "env.scenario=transport", "env.n_agents=2", "env.kwargs=n_packages=3, "
                           "package_mass=5.0"]).env
    assert cfg.scenario_kwargs() == {"n_agents": 2, "n_packages": 3, "package_mass": 5.0}
    env = cfg.make(num_envs=2, seed=0)
    assert env.group_map == {"agent": ["agent_0", "agent_1"]}
    assert env.full_observation_spec["package", "state"].shape == (2, 3, 4)
    assert parse_overrides(["env=vmas", "env.scenario=navigation"]).env.scenario_kwargs() == {"n_agents": 5}
    assert parse_overrides(["env=vmas", "env.scenario=football"]).env.scenario_kwargs() == {}  # takes no n_agents
    for kwargs, match in (("n_agents=3", "env.kwargs sets n_agents, which a field of env sets for balance"),
                          ("mass", "env.kwargs must be name=value pairs with Python literal values, got 'mass'"),
                          ("mass=heavy", "got 'mass=heavy'")):
        with pytest.raises(ConfigError, match=match):
            parse_overrides(["env=vmas", "env.scenario=balance", f"env.kwargs={kwargs}"]).env.scenario_kwargs()


@pytest.mark.parametrize("scenario, sizes, other", [
    ("balance", ["env.n_agents=3"], ["env.n_agents=4"]),
    ("navigation", ["env.n_agents=2"], ["env.n_agents=4"]),
    ("transport", ["env.n_agents=3", "env.kwargs=n_packages=2"], ["env.n_agents=5"]),
])
@pytest.mark.slow
def test_cli_trains_hgat_vb_on_any_scenario(tmp_path, scenario, sizes, other):
    out_dir = tmp_path / "run"
    assert cli_main(["train", "algo=hgat_vb", "env=vmas", f"env.scenario={scenario}", *sizes, "env.num_envs=4",
                     "env.max_steps=20", "training.total_frames=160", "training.frames_per_batch=80",
                     "training.warmup_frames=80", "training.updates_per_batch=1", "training.batch_size=16",
                     "training.eval_episodes=0", "training.progress=false", "training.logger=none",
                     "training.threads=1", "model.hidden=16", "model.dtype=fp32", f"training.out_dir={out_dir}"]) == 0
    history = [json.loads(line) for line in (out_dir / "history.jsonl").read_text().splitlines()]
    assert [h["updates"] for h in history] == [1, 2]
    losses = torch.tensor([h["train/agent_loss_qvalue"] for h in history])
    assert bool(losses.isfinite().all()) and bool((losses > 0).all())
    result = tmp_path / "eval.json"
    assert cli_main(["evaluate", "--checkpoint", str(out_dir / "checkpoint.pt"), "--episodes", "2", "--chunk", "2",
                     "--out", str(result), *other]) == 0  # the HGAT policy at another number of agents
    data = json.loads(result.read_text())
    assert data["env"]["scenario"] == scenario and data["env"]["n_agents"] == int(other[0].split("=")[1])
    assert data["metrics"] == {}
