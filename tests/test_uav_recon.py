"""UAV recon: hand-computed rewards, masks, metrics, resets, seeding and argument checks (docs/contract.md §5)."""
import math
import re

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from torchrl_hgat.envs import UAVReconEnv

STAY, EAST, WEST, NORTH, SOUTH = 4, 0, 1, 2, 3


def states(uavs, pois):
    """A reset TensorDict holding the given UAV ``[B, N, 4]`` and PoI ``[B, n, 2]`` states."""
    uavs, pois = torch.tensor(uavs, dtype=torch.float32), torch.tensor(pois, dtype=torch.float32)
    return TensorDict({"uav": TensorDict({"state": uavs}, batch_size=uavs.shape[:2]),
                       "poi": TensorDict({"state": pois}, batch_size=pois.shape[:2])}, batch_size=uavs.shape[:1])


def world(uavs, pois, episode_length=100, **kwargs):
    """One world with UAVs ``[(x, y, vx, vy), ...]`` and PoIs ``[(x, y), ...]`` placed by hand."""
    env = UAVReconEnv(num_envs=1, n_uavs=len(uavs), n_pois=len(pois), episode_length=episode_length, seed=0, **kwargs)
    return env, env.reset(set_state=True, tensordict=states([uavs], [pois]))


def step(env, td, actions):
    td[("uav", "action")] = torch.tensor([actions])
    return env.step(td)["next"]


def rewards(td):
    return td[("uav", "reward")][0, :, 0].tolist()


def test_individual_reward_is_count_over_energy():
    env, td = world([(50, 50, 0, 0)], [(55, 50), (50, 58), (80, 80)])
    assert rewards(step(env, td, [STAY])) == pytest.approx([2 / 0.5])


def test_no_individual_poi_gives_minus_one():
    env, td = world([(100, 100, 0, 0)], [(10, 10)])
    assert rewards(step(env, td, [STAY])) == pytest.approx([-1 / 0.5])


def test_shared_reward_splits_by_number_of_coverers():
    # PoI (53, 50) is covered by both UAVs, (45, 50) by UAV 0 alone.
    env, td = world([(50, 50, 0, 0), (56, 50, 0, 0)], [(53, 50), (45, 50)])
    r0 = (1.0 + 0.1 * 0.5) / 0.5
    r1 = (-1.0 + 0.1 * 0.5) / 0.5
    assert rewards(step(env, td, [STAY, STAY])) == pytest.approx([r0, r1])


def test_three_coverers_share_a_third():
    env, td = world([(50, 50, 0, 0), (52, 50, 0, 0), (50, 52, 0, 0)], [(51, 51)])
    r = (-1.0 + 0.1 / 3) / 0.5
    assert rewards(step(env, td, [STAY] * 3)) == pytest.approx([r] * 3)


def test_energy_divides_reward_and_grows_with_speed():
    env, td = world([(100, 100, 0, 0)], [(110, 100)])
    nxt = step(env, td, [EAST])  # v = (5, 0), P = (105, 100), E = 0.5 + 0.5 * 0.5
    assert nxt[("uav", "state")][0, 0].tolist() == pytest.approx([105, 100, 5, 0])
    assert rewards(nxt) == pytest.approx([1 / 0.75])
    assert nxt["metrics", "energy"].item() == pytest.approx(0.75)


def test_speed_is_scaled_back_to_max_speed():
    env, td = world([(100, 100, 10, 0), (50, 50, 8, 0)], [(0, 0)])
    nxt = step(env, td, [NORTH, NORTH])
    s = 10 / math.sqrt(125)
    assert nxt[("uav", "state")][0, 0].tolist() == pytest.approx([100 + 10 * s, 100 + 5 * s, 10 * s, 5 * s], rel=1e-5)
    assert nxt[("uav", "state")][0, 1].tolist() == pytest.approx([58, 55, 8, 5])


def test_border_clamps_zeroes_velocity_and_pays_penalty_once():
    env, td = world([(198, 100, 5, 0), (199, 199, 5, 5), (100, 100, 0, 0)], [(0, 0)])
    nxt = step(env, td, [EAST, EAST, STAY])
    state = nxt[("uav", "state")][0]
    assert state[0].tolist() == pytest.approx([200, 100, 0, 0])
    assert state[1].tolist() == pytest.approx([200, 200, 0, 0])  # both walls hit: one penalty
    # Energy after the wall correction is hover only: r = -1 / 0.5 - penalty.
    assert rewards(nxt) == pytest.approx([-3.0, -3.0, -2.0])


def test_masks_use_strict_ranges_and_self_loops():
    # UAV 1 is exactly obs_range from UAV 0, UAV 2 exactly comm_range from UAV 0.
    env, td = world([(50, 50, 0, 0), (65, 50, 0, 0), (80, 50, 0, 0)], [(64.5, 50), (95, 50)])
    obs_uav = td[("uav", "obs_mask", "uav")][0]
    comm = td[("uav", "comm_mask", "uav")][0]
    obs_poi = td[("uav", "obs_mask", "poi")][0]
    assert obs_uav.tolist() == [[True, False, False], [False, True, False], [False, False, True]]
    assert comm.tolist() == [[True, True, False], [True, True, True], [False, True, True]]
    assert obs_poi.tolist() == [[True, False], [True, False], [False, False]]
    nxt = step(env, td, [STAY] * 3)
    assert torch.equal(nxt[("uav", "obs_mask", "poi")], td[("uav", "obs_mask", "poi")])


def test_metrics_on_constructed_trajectory():
    # PoI A is covered at t=1, 2; PoI B at t=3; the UAV speeds up 0 -> 5 -> 10.
    env, td = world([(50, 50, 0, 0)], [(55, 50), (72, 50)], episode_length=3)
    assert [td["metrics", m].item() for m in ("coverage", "fairness", "energy")] == [0, 0, 0]
    expected = [  # (coverage, fairness, energy, done) after each timeslot
        (1 / 2, 1 / 2, 0.5, False),
        (2 / 4, 4 / 8, (0.5 + 0.75) / 2, False),
        (3 / 6, 9 / 10, (0.5 + 0.75 + 1.0) / 3, True),
    ]
    for action, (c, f, e, done) in zip([STAY, EAST, EAST], expected):
        td = step(env, td, [action])
        got = [td["metrics", m].item() for m in ("coverage", "fairness", "energy")]
        assert got == pytest.approx([c, f, e])
        assert td["done"].item() is done and td["truncated"].item() is done and not td["terminated"].item()


def test_fairness_is_zero_when_nothing_is_covered():
    env, td = world([(150, 150, 0, 0)], [(10, 10), (20, 20)])
    td = step(env, td, [STAY])
    assert td["metrics", "coverage"].item() == 0 and td["metrics", "fairness"].item() == 0


def test_worlds_in_a_batch_are_independent():
    uavs = [[(50, 50, 0, 0), (56, 50, 0, 0)], [(198, 100, 5, 0), (10, 10, 0, 0)]]
    pois = [[(53, 50), (45, 50)], [(12, 10), (100, 100)]]
    env = UAVReconEnv(num_envs=2, n_uavs=2, n_pois=2, seed=0)
    td = env.reset(set_state=True, tensordict=states(uavs, pois))
    td[("uav", "action")] = torch.tensor([[STAY, STAY], [EAST, STAY]])
    batched = env.step(td)["next"]
    for b in range(2):
        single, tds = world(uavs[b], pois[b])
        alone = step(single, tds, td[("uav", "action")][b].tolist())
        assert torch.allclose(alone[("uav", "reward")][0], batched[("uav", "reward")][b])
        assert torch.equal(alone[("uav", "obs_mask", "poi")][0], batched[("uav", "obs_mask", "poi")][b])


def test_partial_reset_leaves_other_worlds_untouched():
    env = UAVReconEnv(num_envs=3, n_uavs=4, n_pois=10, episode_length=50, seed=3)
    td = env.rollout(5, break_when_any_done=False)[..., -1]["next"]
    before = td.clone()
    td["_reset"] = torch.tensor([[False], [True], [False]])
    out = env.reset(td)
    for b in (0, 2):
        assert (out[b].exclude("_reset") == before[b]).all()
    assert not torch.equal(out[("uav", "state")][1], before[("uav", "state")][1])
    assert out["metrics", "coverage"][1].item() == 0 and (out[("uav", "state")][1, :, 2:] == 0).all()


def test_finished_worlds_reset_on_their_own_in_rollout():
    env = UAVReconEnv(num_envs=2, n_uavs=2, n_pois=5, episode_length=3, seed=0)
    roll = env.rollout(7, break_when_any_done=False)
    done = roll["next", "done"][..., 0]
    assert done[:, 2].all() and done[:, 5].all() and done.sum() == 4
    # After the reset the first step's running metrics are those of one timeslot again.
    assert (roll["metrics", "energy"][:, 3] == 0).all()


def test_same_seed_same_episode_and_other_seed_differs():
    def run(seed, dist):
        env = UAVReconEnv(num_envs=2, n_uavs=3, n_pois=9, poi_distribution=dist, seed=seed)
        actions = torch.randint(0, 5, (6, 2, 3), generator=torch.Generator().manual_seed(1))
        td, out = env.reset(), []
        for a in actions:
            td[("uav", "action")] = a
            td = env.step(td)["next"]
            out.append(td.clone())
        return torch.stack(out)

    for dist in ("uniform", "clustered"):
        a, b, c = run(5, dist), run(5, dist), run(6, dist)
        assert (a == b).all()
        assert not torch.equal(a[("poi", "state")], c[("poi", "state")])


def test_reset_without_set_state_ignores_given_states():
    env, td = world([(50, 50, 0, 0)], [(55, 50)])
    given = td[("uav", "state")].clone()
    assert not torch.equal(env.reset(td)[("uav", "state")], given)


def test_set_seed_reproduces():
    env = UAVReconEnv(num_envs=2, n_uavs=3, n_pois=4)
    env.set_seed(11)
    first = env.reset()[("poi", "state")].clone()
    env.set_seed(11)
    assert torch.equal(env.reset()[("poi", "state")], first)


def test_clustered_pois_follow_three_hot_spots():
    env = UAVReconEnv(num_envs=64, n_pois=121, poi_distribution="clustered", seed=0)
    pois = env.reset()[("poi", "state")]
    assert pois.min() >= 0 and pois.max() <= 200
    sizes = (41, 40, 40)  # n // 3 each, the remainder to the first cluster
    starts = (0, 41, 81)
    centres = torch.stack([pois[:, s:s + k].mean(1) for s, k in zip(starts, sizes)], 1)  # [B, 3, 2]
    gaps = torch.cdist(centres, centres)[:, [0, 0, 1], [1, 2, 2]]
    assert (gaps > 0.25 * 200 * 0.8).all()  # means of 40 draws sit close to their ≥ 50-apart centres
    spread = torch.stack([pois[:, s:s + k].std(1) for s, k in zip(starts, sizes)], 1)
    assert spread.mean().item() == pytest.approx(20, rel=0.15)  # std 0.1 L before clipping
    uniform = UAVReconEnv(num_envs=64, n_pois=121, seed=0).reset()[("poi", "state")]
    assert uniform.std(1).mean().item() > 50


def test_specs_hold_for_several_sizes():
    for n_uavs, n_pois, num_envs in [(1, 1, 1), (3, 7, 4), (20, 120, 2)]:
        check_env_specs(UAVReconEnv(num_envs=num_envs, n_uavs=n_uavs, n_pois=n_pois, episode_length=4, seed=0))


def test_group_map_and_key_layout():
    env = UAVReconEnv(num_envs=2, n_uavs=3, n_pois=5)
    assert env.group_map == {"uav": ["uav_0", "uav_1", "uav_2"]}
    td = env.reset()
    assert td[("uav", "state")].shape == (2, 3, 4) and td[("poi", "state")].shape == (2, 5, 2)
    assert td[("uav", "obs_mask", "poi")].dtype == torch.bool
    assert env.action_keys == [("uav", "action")] and env.reward_keys == [("uav", "reward")]


@pytest.mark.parametrize("kwargs, name", [
    (dict(num_envs=0), "num_envs"), (dict(n_uavs=0), "n_uavs"), (dict(n_pois=0), "n_pois"),
    (dict(episode_length=0), "episode_length"), (dict(recon_range=0.0), "recon_range"),
    (dict(obs_range=-1.0), "obs_range"), (dict(comm_range=0), "comm_range"), (dict(area_size=0), "area_size"),
    (dict(max_speed=0), "max_speed"), (dict(acc=-5), "acc"), (dict(hover_energy=0), "hover_energy"),
    (dict(penalty=-1), "penalty"), (dict(poi_distribution="gaussian"), "poi_distribution"),
])
def test_bad_arguments_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        UAVReconEnv(**kwargs)


@pytest.mark.parametrize("name", ["num_envs", "n_uavs", "n_pois", "episode_length"])
@pytest.mark.parametrize("value", [0, -3, 2.0, "4", True, None])
def test_counts_must_be_ints_of_at_least_one(name, value):
    with pytest.raises(ValueError, match=rf"^{name} must be an int >= 1, got {re.escape(repr(value))}$"):
        UAVReconEnv(**{name: value})


@pytest.mark.parametrize("name", ["area_size", "recon_range", "obs_range", "comm_range", "max_speed", "acc"])
@pytest.mark.parametrize("value", [0, -1.5, float("nan"), "10", None])
def test_sizes_ranges_and_speeds_must_be_positive_numbers(name, value):
    with pytest.raises(ValueError, match=rf"^{name} must be a number > 0, got "):
        UAVReconEnv(**{name: value})


def test_numpy_scalars_are_accepted():
    env = UAVReconEnv(num_envs=np.int64(2), n_uavs=np.int32(3), n_pois=np.int64(4), obs_range=np.float32(12.5))
    assert (env.num_envs, env.n_uavs, env.obs_range) == (2, 3, 12.5) and type(env.num_envs) is int


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
@pytest.mark.parametrize("device", ["cuda", "cuda:1", torch.device("cuda")])
def test_cuda_without_cuda_raises_one_line_value_error(device):
    with pytest.raises(ValueError, match=r"^device 'cuda(:1)?' is not available on this machine "
                                         r"\(torch\.cuda\.is_available\(\) is False\); use device='cpu'$"):
        UAVReconEnv(device=device)


def test_device_index_beyond_the_machine_and_unknown_device_raise():
    with pytest.raises(ValueError, match=r"^device 'cuda:99' is not available on this machine"):
        UAVReconEnv(device="cuda:99")
    with pytest.raises(ValueError, match=r"^device must be a device this machine has, such as 'cpu', got 'gpu'"):
        UAVReconEnv(device="gpu")


@pytest.mark.parametrize("bad", [5, -1])
def test_action_outside_range_raises(bad):
    env, td = world([(50, 50, 0, 0)], [(0, 0)])
    with pytest.raises(ValueError, match=r"0\.\.4"):
        step(env, td, [bad])


def test_reset_state_outside_area_or_wrong_shape_raises():
    env = UAVReconEnv(num_envs=1, n_uavs=1, n_pois=1)
    with pytest.raises(ValueError, match="uav"):
        env.reset(set_state=True, tensordict=states([[(250.0, 0, 0, 0)]], [[(0, 0)]]))
    with pytest.raises(ValueError, match="shape"):
        env.reset(set_state=True, tensordict=states([[(50.0, 0, 0, 0)]], [[(0, 0), (1, 1)]]))
