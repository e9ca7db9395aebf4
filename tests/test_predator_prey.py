"""Predator–prey: elimination, rewards, the 10·S bonus, termination, score and masks (docs/contract.md §6)."""
import re

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from torchrl_hgat.envs import PredatorPreyEnv

STAY, EAST, WEST, NORTH, SOUTH = 4, 0, 1, 2, 3


def world(predators, prey, alive=None, episode_length=10, **kwargs):
    """One world with predators and prey ``[(x, y, vx, vy), ...]`` placed by hand."""
    env = PredatorPreyEnv(num_envs=1, n_predators=len(predators), n_prey=len(prey), episode_length=episode_length,
                          seed=0, **kwargs)
    p, q = torch.tensor([predators], dtype=torch.float32), torch.tensor([prey], dtype=torch.float32)
    prey_td = TensorDict({"state": q}, batch_size=q.shape[:2])
    if alive is not None:
        prey_td["alive"] = torch.tensor([alive])
    td = TensorDict({"predator": TensorDict({"state": p}, batch_size=p.shape[:2]), "prey": prey_td}, batch_size=[1])
    return env, env.reset(td, set_state=True)


def step(env, td, predator_actions, prey_actions):
    td[("predator", "action")] = torch.tensor([predator_actions])
    td[("prey", "action")] = torch.tensor([prey_actions])
    return env.step(td)["next"]


def reward(td, group):
    return td[(group, "reward")][0, :, 0].tolist()


def test_prey_in_attack_range_is_eliminated_with_plus_minus_ten():
    env, td = world([(50, 50, 0, 0), (90, 90, 0, 0)], [(55, 50, 0, 0), (10, 10, 0, 0)])
    nxt = step(env, td, [STAY, STAY], [STAY, STAY])
    assert reward(nxt, "predator") == [10.0, 0.0]
    assert reward(nxt, "prey") == [-10.0, 0.0]
    assert nxt[("prey", "alive")][0].tolist() == [False, True]
    assert not nxt["done"].item() and nxt["metrics", "score"].item() == 0


def test_caught_is_the_fraction_of_prey_eliminated_so_far():
    env, td = world([(50, 50, 0, 0), (20, 20, 0, 0)],
                    [(53, 50, 0, 0), (20, 26, 0, 0), (90, 10, 0, 0), (10, 90, 0, 0)])
    assert td["metrics", "caught"].item() == 0
    td = step(env, td, [STAY, STAY], [STAY] * 4)  # two of four fall
    assert td["metrics", "caught"].item() == 0.5
    td = step(env, td, [STAY, STAY], [STAY] * 4)  # nobody else in range
    assert td["metrics", "caught"].item() == 0.5 and td["metrics", "score"].item() == 0


def test_every_predator_in_range_is_paid_and_one_can_take_two():
    env, td = world([(50, 50, 0, 0), (57, 50, 0, 0), (20, 20, 0, 0)],
                    [(53, 50, 0, 0), (20, 26, 0, 0), (22, 20, 0, 0), (90, 10, 0, 0)])
    nxt = step(env, td, [STAY] * 3, [STAY] * 4)
    assert reward(nxt, "predator") == [10.0, 10.0, 20.0]
    assert reward(nxt, "prey") == [-10.0, -10.0, -10.0, 0.0]


def test_attack_range_is_strict():
    env, td = world([(50, 50, 0, 0)], [(58, 50, 0, 0), (90, 90, 0, 0)])
    nxt = step(env, td, [STAY], [STAY, STAY])
    assert nxt[("prey", "alive")][0].tolist() == [True, True]


def test_last_prey_falling_terminates_with_score_and_bonus():
    env, td = world([(50, 50, 0, 0), (90, 90, 0, 0)], [(55, 50, 0, 0)], episode_length=10)
    nxt = step(env, td, [STAY, STAY], [STAY])  # falls at t = 1: S = 0.9
    assert nxt["terminated"].item() and nxt["done"].item() and not nxt["truncated"].item()
    assert nxt["metrics", "score"].item() == pytest.approx(0.9)
    assert reward(nxt, "predator") == pytest.approx([10 + 9, 9])


def test_last_prey_falling_at_T_scores_zero_and_terminates():
    env, td = world([(50, 50, 0, 0)], [(70, 50, 0, 0)], episode_length=3)
    td = step(env, td, [STAY], [STAY])
    td = step(env, td, [STAY], [STAY])
    assert not td["done"].item()
    td = step(env, td, [EAST], [STAY])  # x = 55: 15 away, not yet
    assert td["truncated"].item() and not td["terminated"].item() and td["metrics", "score"].item() == 0

    env, td = world([(50, 50, 0, 0)], [(68, 50, 0, 0)], episode_length=3)
    td = step(env, td, [STAY], [STAY])
    td = step(env, td, [EAST], [STAY])  # x = 55
    assert td[("prey", "alive")].all()
    td = step(env, td, [EAST], [STAY])  # v = 10: x = 65, prey 3 away at t = T
    assert td["terminated"].item() and not td["truncated"].item()
    assert td["metrics", "score"].item() == 0
    assert reward(td, "predator") == [10.0]


def test_dead_prey_is_frozen_and_out_of_every_mask():
    env, td = world([(50, 50, 0, 0), (10, 90, 0, 0)], [(52, 50, 3, 0), (40, 50, 0, 0)], episode_length=10)
    nxt = step(env, td, [STAY, STAY], [STAY, STAY])  # prey 0 moves to 55: eliminated, velocity 0
    frozen = nxt[("prey", "state")][0, 0].tolist()
    assert frozen == pytest.approx([55, 50, 0, 0])
    assert nxt[("prey", "reward")][0, 0].item() == -10
    nxt = step(env, nxt, [STAY, STAY], [EAST, STAY])
    assert nxt[("prey", "state")][0, 0].tolist() == pytest.approx(frozen)
    assert nxt[("prey", "reward")][0, 0].item() == 0 and nxt[("predator", "reward")][0, 0].item() == 0
    prey = nxt["prey"]
    assert not prey["obs_mask", "predator"][0, 0].any() and not prey["obs_mask", "prey"][0, 0].any()
    assert not prey["comm_mask", "prey"][0, 0].any() and not prey["comm_mask", "prey"][0, :, 0].any()
    assert not nxt[("predator", "obs_mask", "prey")][0, :, 0].any()
    assert prey["obs_mask", "prey"][0, 1, 1]  # the live prey still sees itself


def test_masks_from_known_positions():
    env, td = world([(10, 10, 0, 0), (10, 40, 0, 0)], [(10, 39, 0, 0), (60, 10, 0, 0), (10, 70, 0, 0)],
                    comm_range=30.0)
    pred, prey = td["predator"], td["prey"]
    assert pred["obs_mask", "predator"][0].tolist() == [[True, False], [False, True]]
    assert pred["obs_mask", "prey"][0].tolist() == [[True, False, False], [True, False, False]]
    assert pred["comm_mask", "predator"][0].tolist() == [[True, False], [False, True]]  # exactly 30 apart
    assert prey["obs_mask", "predator"][0].tolist() == [[True, True], [False, False], [False, False]]
    assert prey["obs_mask", "prey"][0].tolist() == [[True, False, False], [False, True, False], [False, False, True]]
    assert prey["comm_mask", "prey"][0].tolist() == [[True, False, False], [False, True, False], [False, False, True]]


def test_speeds_and_accelerations_per_group():
    env, td = world([(50, 50, 0, 0)], [(10, 10, 0, 0)])
    nxt = step(env, td, [NORTH], [EAST])
    assert nxt[("predator", "state")][0, 0].tolist() == pytest.approx([50, 55, 0, 5])
    assert nxt[("prey", "state")][0, 0].tolist() == pytest.approx([16, 10, 6, 0])
    for _ in range(3):
        nxt = step(env, nxt, [NORTH], [EAST])
    assert nxt[("predator", "state")][0, 0, 3].item() == pytest.approx(10)
    assert nxt[("prey", "state")][0, 0, 2].item() == pytest.approx(12)


def test_walls_clamp_positions_without_penalty():
    env, td = world([(99, 50, 5, 0)], [(1, 1, -6, -6)])
    nxt = step(env, td, [EAST], [SOUTH])
    assert nxt[("predator", "state")][0, 0].tolist() == pytest.approx([100, 50, 0, 0])
    assert nxt[("prey", "state")][0, 0].tolist() == pytest.approx([0, 0, 0, 0])
    assert reward(nxt, "predator") == [0.0] and reward(nxt, "prey") == [0.0]


def test_survivors_truncate_with_zero_score():
    env, td = world([(10, 10, 0, 0)], [(90, 90, 0, 0), (50, 50, 0, 0)], episode_length=4)
    for t in range(4):
        td = step(env, td, [STAY], [STAY, STAY])
        assert td["truncated"].item() is (t == 3) and td["done"].item() is (t == 3)
        assert not td["terminated"].item() and td["metrics", "score"].item() == 0


def test_given_dead_prey_at_reset_is_out_of_masks():
    env, td = world([(50, 50, 0, 0)], [(52, 50, 0, 0), (10, 10, 0, 0)], alive=[False, True])
    assert not td[("predator", "obs_mask", "prey")][0, 0, 0]
    nxt = step(env, td, [STAY], [STAY, STAY])
    assert reward(nxt, "predator") == [0.0]


def test_partial_reset_and_seeding():
    env = PredatorPreyEnv(num_envs=3, episode_length=50, seed=2)
    td = env.rollout(4, break_when_any_done=False)[..., -1]["next"]
    before = td.clone()
    td["_reset"] = torch.tensor([[True], [False], [False]])
    out = env.reset(td)
    assert (out[1:].exclude("_reset") == before[1:]).all()
    assert not torch.equal(out[("predator", "state")][0], before[("predator", "state")][0])
    assert out[("prey", "alive")][0].all()

    def run(seed):
        e = PredatorPreyEnv(num_envs=2, seed=seed)
        torch.manual_seed(0)
        return e.rollout(6, break_when_any_done=False)

    assert (run(4) == run(4)).all()
    assert not torch.equal(run(4)[("prey", "state")], run(5)[("prey", "state")])


def test_specs_and_group_map():
    for p, q, b in [(1, 1, 1), (5, 5, 3), (3, 8, 2)]:
        env = PredatorPreyEnv(num_envs=b, n_predators=p, n_prey=q, episode_length=5, seed=0)
        check_env_specs(env)
    assert set(env.group_map) == {"predator", "prey"} and len(env.group_map["prey"]) == 8


def test_search_shaping_pays_gamma_phi_next_minus_phi_to_the_nearest_live_prey():
    # phi = -(distance to the nearest live prey) / obs_range; reward += c * (gamma * phi' - phi)
    env, td = world([(20, 50, 0, 0), (90, 90, 0, 0)], [(80, 50, 0, 0), (90, 60, 0, 0)], search_shaping=2.0,
                    shaping_gamma=0.5)
    nxt = step(env, td, [EAST, STAY], [STAY, STAY])  # predator 0: 60 -> 55 to prey 0; predator 1: 30 -> 30 to prey 1
    assert reward(nxt, "predator") == pytest.approx([2 * (0.5 * -55 / 30 + 60 / 30), 2 * (0.5 * -1 + 1)])
    nxt = step(env, nxt, [STAY, SOUTH], [STAY, STAY])  # predator 0 coasts to (30, 50), predator 1 reaches (90, 85)
    assert reward(nxt, "predator") == pytest.approx([2 * (0.5 * -50 / 30 + 55 / 30), 2 * (0.5 * -25 / 30 + 1)])
    # the nearest prey falls: phi' is the distance to the next one
    env2, td2 = world([(50, 50, 0, 0)], [(55, 50, 0, 0), (50, 80, 0, 0)], search_shaping=1.0, shaping_gamma=1.0)
    nxt2 = step(env2, td2, [STAY], [STAY, STAY])
    assert reward(nxt2, "predator") == pytest.approx([10 + (-30 / 30 + 5 / 30)])


def test_search_shaping_is_zero_potential_once_the_last_prey_falls():
    env, td = world([(50, 50, 0, 0), (90, 50, 0, 0)], [(55, 50, 0, 0)], episode_length=10, search_shaping=1.0,
                    shaping_gamma=0.9)
    nxt = step(env, td, [STAY, STAY], [STAY])  # falls at t = 1: S = 0.9, phi' = 0
    assert nxt["terminated"].item()
    assert reward(nxt, "predator") == pytest.approx([10 + 9 + 5 / 30, 9 + 35 / 30])


def test_search_shaping_restarts_from_the_reset_state_and_is_off_by_default():
    env, td = world([(20, 50, 0, 0)], [(80, 50, 0, 0)], search_shaping=1.0, shaping_gamma=1.0)
    state = TensorDict({"predator": TensorDict({"state": torch.tensor([[[70.0, 50, 0, 0]]])}, batch_size=[1, 1]),
                        "prey": TensorDict({"state": torch.tensor([[[10.0, 50, 0, 0]]])}, batch_size=[1, 1])},
                       batch_size=[1])
    td = env.reset(state, set_state=True)  # phi = -60 / 30 from this state, not from the first
    nxt = step(env, td, [WEST], [STAY])
    assert reward(nxt, "predator") == pytest.approx([-55 / 30 + 60 / 30])
    plain, td = world([(20, 50, 0, 0)], [(80, 50, 0, 0)])
    assert plain.search_shaping == 0 and reward(step(plain, td, [EAST], [STAY]), "predator") == [0.0]


def test_search_shaping_is_the_same_without_masks():
    kwargs = dict(num_envs=4, n_predators=6, n_prey=5, area_size=60.0, search_shaping=1.5, shaping_gamma=0.95)
    dense, sparse = PredatorPreyEnv(masks="dense", seed=3, **kwargs), PredatorPreyEnv(masks="none", seed=3, **kwargs)
    td_d, td_s = dense.reset(), sparse.reset()
    gen = torch.Generator().manual_seed(0)
    for _ in range(12):
        actions = {g: torch.randint(0, 5, (4, n), generator=gen) for g, n in (("predator", 6), ("prey", 5))}
        for td in (td_d, td_s):
            for g, a in actions.items():
                td[(g, "action")] = a
        td_d, td_s = dense.step(td_d)["next"], sparse.step(td_s)["next"]
        torch.testing.assert_close(td_s[("predator", "reward")], td_d[("predator", "reward")], rtol=0, atol=0)
        if td_d["done"].any():
            break


@pytest.mark.parametrize("kwargs, name", [
    (dict(search_shaping=-1.0), "search_shaping"), (dict(shaping_gamma=1.5), "shaping_gamma"),
    (dict(num_envs=0), "num_envs"), (dict(n_predators=0), "n_predators"), (dict(n_prey=0), "n_prey"),
    (dict(attack_range=0), "attack_range"), (dict(obs_range=-2), "obs_range"), (dict(comm_range=0), "comm_range"),
    (dict(area_size=-1), "area_size"), (dict(predator_max_speed=0), "predator_max_speed"),
    (dict(prey_max_speed=0), "prey_max_speed"), (dict(episode_length=0), "episode_length"),
])
def test_bad_arguments_raise_value_error_naming_them(kwargs, name):
    with pytest.raises(ValueError, match=name):
        PredatorPreyEnv(**kwargs)


@pytest.mark.parametrize("name", ["num_envs", "n_predators", "n_prey", "episode_length"])
@pytest.mark.parametrize("value", [0, -2, 5.0, "5", False, None])
def test_counts_must_be_ints_of_at_least_one(name, value):
    with pytest.raises(ValueError, match=rf"^{name} must be an int >= 1, got {re.escape(repr(value))}$"):
        PredatorPreyEnv(**{name: value})


@pytest.mark.parametrize("name", ["area_size", "attack_range", "obs_range", "comm_range", "predator_max_speed",
                                  "prey_max_speed"])
@pytest.mark.parametrize("value", [0, -0.5, float("nan"), "8", None])
def test_sizes_ranges_and_speeds_must_be_positive_numbers(name, value):
    with pytest.raises(ValueError, match=rf"^{name} must be a number > 0, got "):
        PredatorPreyEnv(**{name: value})


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_without_cuda_raises_one_line_value_error():
    with pytest.raises(ValueError, match=r"^device 'cuda' is not available on this machine "
                                         r"\(torch\.cuda\.is_available\(\) is False\); use device='cpu'$"):
        PredatorPreyEnv(device="cuda")


def test_action_outside_range_raises():
    env, td = world([(50, 50, 0, 0)], [(10, 10, 0, 0)])
    with pytest.raises(ValueError, match="prey"):
        step(env, td, [STAY], [7])
