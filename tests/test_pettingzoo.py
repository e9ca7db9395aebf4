"""The PettingZoo ParallelEnvs (envs/pettingzoo_envs.py): PettingZoo's API test, the native env's exact
rewards, masks, states and metrics for the same seed and actions (directly and through TorchRL's
PettingZooWrapper), seeding, rendering and argument errors."""
import warnings

import numpy as np
import pytest
import torch

pytest.importorskip("pettingzoo")
with warnings.catch_warnings():  # pettingzoo.test imports its classic envs, which warn about their old API
    warnings.simplefilter("ignore", DeprecationWarning)
    from pettingzoo.test import parallel_api_test  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.envs.libs.pettingzoo import PettingZooWrapper  # noqa: E402
from torchrl.envs.utils import check_env_specs  # noqa: E402

from torchrl_hgat.envs import (PredatorPreyEnv, PredatorPreyParallelEnv, UAVReconEnv,  # noqa: E402
                               UAVReconParallelEnv)

# small worlds: UAVs that cover PoIs and hit walls; predators that take some prey, then the last (termination)
UAV_KW = dict(n_uavs=4, n_pois=30, area_size=60.0, episode_length=12)
PP_KW = dict(n_predators=3, n_prey=3, area_size=50.0, episode_length=30)
CASES = [(UAVReconParallelEnv, UAVReconEnv, UAV_KW), (PredatorPreyParallelEnv, PredatorPreyEnv, PP_KW)]
IDS = ["uav_recon", "predator_prey"]
# TorchRL's wrapper warns that it is tested with pettingzoo 1.24.3 only
WRAPPER_WARNING = "ignore:PettingZoo in TorchRL is tested using version:UserWarning"


def action_sequence(native, seed: int) -> dict[str, torch.Tensor]:
    """{agent group: int64 [T, n_a]} uniform actions for a whole episode."""
    g = torch.Generator().manual_seed(seed)
    return {a: torch.randint(0, 5, (native.episode_length, len(names)), generator=g)
            for a, names in native.group_map.items()}


def native_td(native, actions: dict[str, torch.Tensor], t: int) -> TensorDict:
    return TensorDict({(a, "action"): act[t].unsqueeze(0) for a, act in actions.items()}, batch_size=[1])


def agent_actions(native, actions: dict[str, torch.Tensor], t: int) -> dict[str, int]:
    return {name: int(actions[a][t, i]) for a, names in native.group_map.items() for i, name in enumerate(names)}


def assert_matches_native(env, obs: dict, infos: dict, ref: TensorDict) -> None:
    """Every agent's observation holds the native states, alive flags and its own mask rows; infos the metrics."""
    native = env.native_env
    metrics = {m: float(ref["metrics", m][0, 0]) for m in ref["metrics"].keys()}
    entity_groups = [g for g in ref.keys() if g not in ("metrics", "done", "terminated", "truncated")]
    for a, names in native.group_map.items():
        for i, name in enumerate(names):
            o = obs[name]
            assert env.observation_space(name).contains(o)
            expected = {"self": ref[a, "state"][0, i]}
            expected.update({g: ref[g, "state"][0] for g in entity_groups})
            expected.update({f"{g}_alive": ref[g, "alive"][0] for g in entity_groups if "alive" in ref[g].keys()})
            expected.update({f"{kind}_{g}": ref[a, kind, g][0, i]
                             for kind in ("obs_mask", "comm_mask") for g in ref[a, kind].keys()})
            assert set(o) == set(expected)
            for key, value in expected.items():
                assert o[key].dtype == value.numpy().dtype and np.array_equal(o[key], value.numpy()), (name, key)
            assert infos[name] == metrics


@pytest.mark.parametrize("pz_cls, native_cls, kw", CASES, ids=IDS)
def test_parallel_api_test_passes(pz_cls, native_cls, kw):
    parallel_api_test(pz_cls(seed=0, **kw), num_cycles=2 * kw["episode_length"])
    parallel_api_test(pz_cls(seed=0), num_cycles=100)  # paper defaults, one whole episode


def test_agents_spaces_and_names():
    env = PredatorPreyParallelEnv(n_predators=2, n_prey=3)
    assert env.possible_agents == ["predator_0", "predator_1", "prey_0", "prey_1", "prey_2"]
    assert env.agents == []
    env.reset(seed=0)
    assert env.agents == env.possible_agents
    assert env.observation_space("prey_1") is env.observation_space("prey_1")
    assert env.action_space("prey_1") is env.action_space("prey_1") and env.action_space("prey_1").n == 5
    assert set(env.observation_space("predator_0").spaces) == {
        "self", "predator", "prey", "prey_alive", "obs_mask_predator", "obs_mask_prey", "comm_mask_predator"}
    assert set(env.observation_space("prey_0").spaces) == {
        "self", "predator", "prey", "prey_alive", "obs_mask_predator", "obs_mask_prey", "comm_mask_prey"}
    assert env.observation_space("prey_0")["prey"].shape == (3, 4)
    uav = UAVReconParallelEnv(n_uavs=3, n_pois=7)
    assert uav.possible_agents == ["uav_0", "uav_1", "uav_2"]
    space = uav.observation_space("uav_2")
    assert {k: (s.shape, s.dtype) for k, s in space.spaces.items()} == {
        "self": ((4,), np.float32), "uav": ((3, 4), np.float32), "poi": ((7, 2), np.float32),
        "obs_mask_uav": ((3,), np.bool_), "obs_mask_poi": ((7,), np.bool_), "comm_mask_uav": ((3,), np.bool_)}
    with pytest.raises(ValueError, match="unknown agent 'uav_3'"):
        uav.observation_space("uav_3")


@pytest.mark.parametrize("pz_cls, native_cls, kw", CASES, ids=IDS)
def test_same_episode_as_native_env(pz_cls, native_cls, kw):
    """Same seed, same actions: exact per-agent rewards, flags, observation rows and metrics at every step."""
    native = native_cls(num_envs=1, seed=7, **kw)
    env = pz_cls(seed=7, **kw)
    actions = action_sequence(native, seed=1)
    ref = native.reset()
    obs, infos = env.reset()
    assert_matches_native(env, obs, infos, ref)
    saw_dead_agent = False
    for t in range(native.episode_length):
        ref = native.step(native_td(native, actions, t))["next"]
        obs, rewards, terminations, truncations, infos = env.step(agent_actions(native, actions, t))
        assert_matches_native(env, obs, infos, ref)
        for a, names in native.group_map.items():
            assert [rewards[name] for name in names] == ref[a, "reward"][0, :, 0].tolist()
        assert set(terminations.values()) == {bool(ref["terminated"])}
        assert set(truncations.values()) == {bool(ref["truncated"])}
        if bool(ref["done"]):
            assert env.agents == []
            break
        assert env.agents == env.possible_agents  # an eliminated prey stays an agent until the episode ends
        saw_dead_agent |= "prey" in ref.keys() and not bool(ref["prey", "alive"].all())
    assert bool(ref["done"])
    if native_cls is PredatorPreyEnv:  # this seed covers both: a dead prey mid-episode, then termination
        assert saw_dead_agent and bool(ref["terminated"]) and infos["predator_0"]["score"] > 0
    else:
        assert bool(ref["truncated"]) and infos["uav_0"]["coverage"] > 0
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({})


@pytest.mark.filterwarnings(WRAPPER_WARNING)
@pytest.mark.parametrize("pz_cls, native_cls, kw", CASES, ids=IDS)
def test_torchrl_wrapper_reproduces_native_env(pz_cls, native_cls, kw):
    """PettingZooWrapper (parallel, default prefix grouping, categorical actions, no mask) over the env."""
    native = native_cls(num_envs=1, seed=11, **kw)
    wrapped = PettingZooWrapper(pz_cls(**kw), use_mask=False, categorical_actions=True)
    assert wrapped.parallel and wrapped.group_map == native.group_map
    actions = action_sequence(native, seed=2)
    ref, td = native.reset(), wrapped.reset(seed=11)
    for t in range(native.episode_length):
        for a in native.group_map:  # the observation rows of the native masks and states
            for kind in ("obs_mask", "comm_mask"):
                for g in ref[a, kind].keys():
                    assert torch.equal(td[a, "observation", f"{kind}_{g}"], ref[a, kind, g][0])
            assert torch.equal(td[a, "observation", "self"], ref[a, "state"][0])
        ref = native.step(native_td(native, actions, t))["next"]
        td = wrapped.step(TensorDict({(a, "action"): act[t] for a, act in actions.items()}, batch_size=[]))["next"]
        for a in native.group_map:
            assert torch.equal(td[a, "reward"], ref[a, "reward"][0])
            for m in ref["metrics"].keys():
                assert torch.equal(td[a, "info", m], ref["metrics", m][0].expand(len(native.group_map[a])))
        for flag in ("done", "terminated", "truncated"):
            assert torch.equal(td[flag], ref[flag][0])
        if bool(ref["done"]):
            break
    assert bool(td["done"])
    check_env_specs(wrapped)  # the Dict observations became a nested Composite that the wrapper fills


def test_no_masks_mode_gives_states_only():
    env = UAVReconParallelEnv(n_uavs=3, n_pois=5, masks="none", episode_length=4)
    parallel_api_test(env, num_cycles=8)
    obs, _ = env.reset(seed=0)
    assert set(obs["uav_1"]) == {"self", "uav", "poi"}
    assert np.array_equal(obs["uav_1"]["self"], obs["uav_1"]["uav"][1])


def test_seeded_reset_reproduces():
    env = PredatorPreyParallelEnv(**PP_KW)
    actions = {name: 0 for name in env.possible_agents}
    first, _ = env.reset(seed=5)
    first_step = env.step(actions)
    env.reset(seed=6)
    again, _ = env.reset(seed=5)
    again_step = env.step(actions)
    assert all(np.array_equal(first["prey_0"][k], again["prey_0"][k]) for k in first["prey_0"])
    assert all(np.array_equal(first_step[0]["predator_2"][k], again_step[0]["predator_2"][k])
               for k in first_step[0]["predator_2"])
    assert first_step[1] == again_step[1]
    other, _ = PredatorPreyParallelEnv(**PP_KW).reset(seed=6)
    assert not np.array_equal(first["prey_0"]["prey"], other["prey_0"]["prey"])
    # reset(seed=s) starts the world a native env constructed with seed=s starts
    ref = UAVReconEnv(num_envs=1, seed=5, **UAV_KW).reset()
    obs, _ = UAVReconParallelEnv(**UAV_KW).reset(seed=5)
    assert np.array_equal(obs["uav_0"]["poi"], ref["poi", "state"][0].numpy())


@pytest.mark.parametrize("pz_cls, native_cls, kw", CASES, ids=IDS)
def test_render_is_the_native_frame(pz_cls, native_cls, kw):
    env = pz_cls(render_mode="rgb_array", seed=3, **kw)
    native = native_cls(num_envs=1, seed=3, **kw)
    actions = action_sequence(native, seed=0)
    env.reset()
    native.reset()
    env.step(agent_actions(native, actions, 0))
    native.step(native_td(native, actions, 0))
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    assert np.array_equal(frame, native.render())
    env.close()
    with pytest.warns(UserWarning, match="render_mode"):
        assert pz_cls(**kw).render() is None


def test_argument_errors():
    with pytest.raises(ValueError, match=r"render_mode must be one of \(None, 'rgb_array'\), got 'human'"):
        UAVReconParallelEnv(render_mode="human")
    with pytest.raises(ValueError, match="num_envs must be 1"):
        PredatorPreyParallelEnv(num_envs=4)
    with pytest.raises(ValueError, match="n_uavs"):  # the native env checks its own arguments
        UAVReconParallelEnv(n_uavs=0)
    env = UAVReconParallelEnv(n_uavs=2, n_pois=5)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step({"uav_0": 0, "uav_1": 0})
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"missing \['uav_1'\], unknown \['uav_7'\]"):
        env.step({"uav_0": 0, "uav_7": 0})
    with pytest.raises(ValueError, match="must be in 0..4"):
        env.step({"uav_0": 0, "uav_1": 5})
