"""Heuristic policies: exact action choices on hand-built TensorDicts, and runs through the envs."""
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictSequential

from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv
from torchrl_hgat.heuristics import (
    ChaseNearestPredator,
    FleeNearestPrey,
    GreedyCoveragePolicy,
    RandomPolicy,
    TeamMemoryGreedyPolicy,
    choose_action,
)

EAST, WEST, NORTH, SOUTH, STAY = 0, 1, 2, 3, 4


def within(a, b, r):
    """``[B, n, m]`` bool ``|a_i - b_j| < r`` for positions ``[B, n, 2]``, ``[B, m, 2]``."""
    return torch.cdist(a, b) < r


def uav_td(uavs, pois, obs_range=15.0, comm_range=30.0, poi_seen=None):
    """One UAV-recon world (B=1) with UAVs ``[(x, y, vx, vy)]`` and PoIs ``[(x, y)]``; masks from distances
    unless ``poi_seen`` ``[N][n]`` overrides the PoI observation mask."""
    uav = torch.tensor([uavs], dtype=torch.float32)
    poi = torch.tensor([pois], dtype=torch.float32).reshape(1, -1, 2)
    pos = uav[..., :2]
    seen = within(pos, poi, obs_range) if poi_seen is None else torch.tensor([poi_seen], dtype=torch.bool)
    return TensorDict({
        ("uav", "state"): uav, ("poi", "state"): poi,
        ("uav", "obs_mask", "uav"): within(pos, pos, obs_range),
        ("uav", "obs_mask", "poi"): seen,
        ("uav", "comm_mask", "uav"): within(pos, pos, comm_range),
    }, batch_size=[1])


def pp_td(predators, prey, alive=None, obs_range=30.0):
    """One predator–prey world (B=1); states ``[(x, y, vx, vy)]``; masks from distances, dead prey masked out."""
    pred = torch.tensor([predators], dtype=torch.float32)
    prey_s = torch.tensor([prey], dtype=torch.float32)
    alive = torch.ones(1, len(prey), dtype=torch.bool) if alive is None else torch.tensor([alive])
    near = within(pred[..., :2], prey_s[..., :2], obs_range)
    return TensorDict({
        ("predator", "state"): pred, ("prey", "state"): prey_s, ("prey", "alive"): alive,
        ("predator", "obs_mask", "prey"): near & alive.unsqueeze(1),
        ("prey", "obs_mask", "predator"): near.transpose(1, 2) & alive.unsqueeze(-1),
    }, batch_size=[1])


def actions(policy, td, group):
    return policy(td)[group, "action"][0].tolist()


# ------------------------------------------------------------------ choose_action
def test_choose_action_accelerates_brakes_and_hovers():
    vel = torch.tensor([[0.0, 0.0], [10.0, 0.0], [0.0, 0.0], [0.0, -4.0]])
    desired = torch.tensor([[10.0, 0.0], [0.0, 0.0], [1.0, 0.0], [0.0, 0.0]])
    # full speed ahead east; brake a UAV moving east; too small a wish to act on; brake southward motion
    assert choose_action(vel, desired, acc=5.0, max_speed=10.0).tolist() == [EAST, WEST, STAY, NORTH]


def test_choose_action_compares_velocities_after_the_speed_cap():
    # moving (10, 0): +y gives (10, 5) capped to |v| = 10, which is closer to (6, 8) than (10, 0) is
    a = choose_action(torch.tensor([10.0, 0.0]), torch.tensor([6.0, 8.0]), acc=5.0, max_speed=10.0)
    assert a.item() == NORTH


# ------------------------------------------------------------------ random
def test_random_policy_range_shape_and_reproducibility():
    td = TensorDict({("uav", "state"): torch.zeros(64, 20, 4)}, batch_size=[64])
    a = RandomPolicy("uav", generator=torch.Generator().manual_seed(3))(td.clone())["uav", "action"]
    b = RandomPolicy("uav", generator=torch.Generator().manual_seed(3))(td.clone())["uav", "action"]
    c = RandomPolicy("uav", generator=torch.Generator().manual_seed(4))(td.clone())["uav", "action"]
    assert a.shape == (64, 20) and a.dtype == torch.int64
    assert torch.equal(a, b) and not torch.equal(a, c)
    assert set(a.unique().tolist()) == {0, 1, 2, 3, 4}
    counts = torch.bincount(a.flatten(), minlength=5).float() / a.numel()
    assert torch.allclose(counts, torch.full((5,), 0.2), atol=0.03)


def test_random_policy_keys_and_n_actions():
    policy = RandomPolicy("prey", n_actions=2)
    assert policy.in_keys == [("prey", "state")] and policy.out_keys == [("prey", "action")]
    td = TensorDict({("prey", "state"): torch.zeros(8, 5, 4)}, batch_size=[8])
    assert set(policy(td)["prey", "action"].unique().tolist()) == {0, 1}


# ------------------------------------------------------------------ greedy coverage
def test_greedy_uav_heads_for_an_uncovered_poi_to_its_east():
    td = uav_td([(100, 100, 0, 0)], [(112, 100)])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [EAST]


def test_greedy_uav_heads_north_and_south_for_pois():
    td = uav_td([(100, 100, 0, 0), (100, 30, 0, 0)], [(100, 113), (100, 18)])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [NORTH, SOUTH]


def test_greedy_uav_brakes_over_its_pois():
    td = uav_td([(100, 100, 5, 0)], [(100, 100), (101, 99)])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [WEST]
    td = uav_td([(100, 100, 0, 0)], [(100, 100), (101, 99)])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [STAY]


def test_greedy_uav_leaves_a_poi_to_a_closer_neighbour_that_covers_it():
    # both cover the PoI at (108, 100); UAV 1 is closer, so UAV 0 leaves it and moves away (west),
    # while UAV 1 hovers over it (its pull west and the push from UAV 0 nearly cancel)
    td = uav_td([(100, 100, 0, 0), (110, 100, 0, 0)], [(108, 100)])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [WEST, STAY]


def test_greedy_uav_reads_the_observation_mask():
    # the PoI is east, but not observed: the UAV explores toward the area centre (west)
    td = uav_td([(150, 100, 0, 0)], [(158, 100)], poi_seen=[[False]])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [WEST]
    td = uav_td([(150, 100, 0, 0)], [(158, 100)], poi_seen=[[True]])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [EAST]


def test_team_memory_flies_back_to_a_poi_seen_before_and_forgets_it_in_a_new_episode():
    policy = TeamMemoryGreedyPolicy()
    # step 1: the UAV at (100, 100) moving east sees the PoI at (90, 100) behind it ... (and covers nothing)
    assert actions(policy, uav_td([(100, 100, 10, 0)], [(88, 100)], poi_seen=[[True]]), "uav") == [WEST]
    # step 2: it has flown on and sees nothing; the greedy controller keeps exploring east, the memory turns it west
    far = uav_td([(130, 100, 10, 0)], [(88, 100)], poi_seen=[[False]])
    assert actions(GreedyCoveragePolicy(), far, "uav") == [EAST]
    assert actions(policy, far, "uav") == [WEST]
    # a new episode (the PoIs moved): nothing remembered, so it explores as the greedy controller
    moved = uav_td([(130, 100, 10, 0)], [(60, 100)], poi_seen=[[False]])
    assert actions(policy, moved, "uav") == actions(GreedyCoveragePolicy(), moved, "uav") == [EAST]


def test_team_memory_shares_what_one_uav_saw_and_skips_covered_pois():
    policy = TeamMemoryGreedyPolicy()
    # UAV 0 sees the PoI at (20, 100); UAV 1 at (180, 100), far from it, heads there (west) on the next step
    policy(uav_td([(30, 100, 0, 0), (180, 100, 0, 0)], [(20, 100)], poi_seen=[[True], [False]]))
    td = uav_td([(30, 100, 0, 0), (180, 100, 0, 0)], [(20, 100)], poi_seen=[[False], [False]])
    assert actions(policy, td, "uav")[1] == WEST
    # the same PoI covered by UAV 0 (within the 10 m recon range): UAV 1 explores instead (the greedy choice)
    covered = uav_td([(25, 100, 0, 0), (180, 100, 0, 0)], [(20, 100)], poi_seen=[[False], [False]])
    assert actions(policy, covered, "uav")[1] == actions(GreedyCoveragePolicy(), covered, "uav")[1]


def test_greedy_uav_explorer_turns_back_at_a_wall():
    td = uav_td([(195, 100, 10, 0)], [(20, 20)])
    assert actions(GreedyCoveragePolicy(), td, "uav") == [WEST]


def test_greedy_uav_is_vectorised_over_worlds():
    worlds = [uav_td([(100, 100, 0, 0), (150, 100, 0, 0)], [(112, 100), (20, 20)]),
              uav_td([(100, 100, 5, 0), (100, 30, 0, 0)], [(100, 100), (100, 18)]),
              uav_td([(100, 100, 0, 0), (110, 100, 0, 0)], [(108, 100), (180, 180)])]
    policy = GreedyCoveragePolicy()
    alone = [actions(policy, td.clone(), "uav") for td in worlds]
    batched = policy(torch.cat(worlds))["uav", "action"]
    assert batched.shape == (3, 2) and batched.tolist() == alone


# ------------------------------------------------------------------ predator-prey
def test_predator_chases_prey_to_its_north():
    td = pp_td([(50, 50, 0, 0)], [(50, 70, 0, 0)])
    assert actions(ChaseNearestPredator(), td, "predator") == [NORTH]


def test_predator_chases_the_nearest_live_observed_prey():
    # prey 0 is east but dead (out of the mask); prey 1 west at 20, prey 2 south at 25; prey 3 out of range
    td = pp_td([(50, 50, 0, 0)], [(55, 50, 0, 0), (30, 50, 0, 0), (50, 25, 0, 0), (95, 95, 0, 0)],
               alive=[False, True, True, True])
    assert actions(ChaseNearestPredator(), td, "predator") == [WEST]


def test_predator_leads_a_moving_prey():
    # prey 10 east moving north at 12: aiming at its next position (60, 62) favours +y over +x
    td = pp_td([(50, 50, 0, 0)], [(60, 50, 0, 12)])
    assert actions(ChaseNearestPredator(), td, "predator") == [NORTH]
    assert actions(ChaseNearestPredator(lead=0.0), td, "predator") == [EAST]


def test_predator_without_prey_in_sight_wanders_toward_the_centre():
    td = pp_td([(10, 50, 0, 0), (50, 90, 0, 0)], [(90, 10, 0, 0)])
    assert actions(ChaseNearestPredator(), td, "predator") == [EAST, SOUTH]


def test_prey_flees_west_from_a_predator_to_its_east():
    td = pp_td([(60, 50, 0, 0)], [(50, 50, 0, 0)])
    assert actions(FleeNearestPrey(), td, "prey") == [WEST]


def test_prey_flees_the_nearest_of_two_predators():
    td = pp_td([(50, 70, 0, 0), (50, 40, 0, 0)], [(50, 50, 0, 0)])
    assert actions(FleeNearestPrey(), td, "prey") == [NORTH]


def test_prey_at_a_wall_turns_along_it_instead_of_into_it():
    # predator east of a prey on the west wall: fleeing west is blocked, it turns toward the centre (north)
    td = pp_td([(12, 40, 0, 0)], [(2, 40, 0, 0)])
    assert actions(FleeNearestPrey(), td, "prey") == [NORTH]


def test_prey_without_a_threat_in_sight_brakes():
    td = pp_td([(95, 95, 0, 0)], [(40, 50, 6, 0), (50, 50, 0, 0)])
    assert actions(FleeNearestPrey(), td, "prey") == [WEST, STAY]


def test_predator_prey_policies_are_vectorised_over_worlds():
    worlds = [pp_td([(50, 50, 0, 0), (10, 50, 0, 0)], [(50, 70, 0, 0), (60, 50, 0, 0)]),
              pp_td([(60, 50, 0, 0), (50, 90, 0, 0)], [(50, 50, 0, 0), (2, 40, 0, 0)])]
    batch = torch.cat(worlds)
    for policy, group in ((ChaseNearestPredator(), "predator"), (FleeNearestPrey(), "prey")):
        alone = [actions(policy, td.clone(), group) for td in worlds]
        assert policy(batch.clone())[group, "action"].tolist() == alone


# ------------------------------------------------------------------ through the envs
def episode_metric(env, policy, key):
    """Final value of ``("next", "metrics", key)`` ``[B]`` after one episode of ``policy``."""
    env.set_seed(0)
    ro = env.rollout(env.episode_length, policy, break_when_any_done=False)
    assert ro["next", "done"][:, -1].all()
    return ro["next", "metrics", key][:, -1, 0]


def test_greedy_beats_random_coverage_in_uav_env():
    env = UAVReconEnv(num_envs=8, n_uavs=6, n_pois=40, area_size=100.0, episode_length=40, seed=0)
    random = episode_metric(env, RandomPolicy("uav", generator=torch.Generator().manual_seed(0)), "coverage")
    greedy = episode_metric(env, GreedyCoveragePolicy(area_size=100.0), "coverage")
    assert greedy.mean() > 2 * random.mean()
    assert (greedy > random).all()


def test_greedy_reaches_the_reference_coverage_at_paper_size():
    # measured references (N = 20, uniform PoIs): random C ≈ 0.125, a nearest-uncovered-PoI heuristic C ≈ 0.264 (N = 20, n = 120)
    env = UAVReconEnv(num_envs=8, seed=0)
    greedy = episode_metric(env, GreedyCoveragePolicy(), "coverage")
    assert greedy.mean() > 0.264


def test_heuristic_actions_are_valid_through_the_env():
    env = UAVReconEnv(num_envs=4, n_uavs=5, n_pois=30, episode_length=10, seed=1)
    ro = env.rollout(10, GreedyCoveragePolicy())
    a = ro["uav", "action"]
    assert a.shape == (4, 10, 5) and a.dtype == torch.int64 and a.min() >= 0 and a.max() <= 4


def first_episode(env, policy):
    """Per world: (score, live prey) at the end of its first episode."""
    env.set_seed(0)
    ro = env.rollout(env.episode_length, policy, break_when_any_done=False)
    end = ro["next", "done"][..., 0].float().argmax(1)
    rows = torch.arange(env.num_envs)
    return ro["next", "metrics", "score"][rows, end, 0], ro["next", "prey", "alive"][rows, end].sum(-1).float()


def test_chasing_predators_beat_random_ones_and_fleeing_prey_outlast_random_ones():
    env = PredatorPreyEnv(num_envs=64, seed=0)
    g = torch.Generator().manual_seed(0)
    rand_rand = first_episode(env, TensorDictSequential(RandomPolicy("predator", generator=g), RandomPolicy("prey", generator=g)))
    chase_rand = first_episode(env, TensorDictSequential(ChaseNearestPredator(), RandomPolicy("prey", generator=g)))
    rand_flee = first_episode(env, TensorDictSequential(RandomPolicy("predator", generator=g), FleeNearestPrey()))
    chase_flee = first_episode(env, TensorDictSequential(ChaseNearestPredator(), FleeNearestPrey()))
    assert chase_rand[0].mean() > rand_rand[0].mean() + 0.1      # predators finish the prey sooner
    assert rand_flee[1].mean() > rand_rand[1].mean() + 0.5       # more prey survive random predators
    assert chase_flee[0].mean() < chase_rand[0].mean() - 0.05    # and chasers take longer


def test_predator_prey_heuristics_act_the_same_without_masks():
    """env.masks=none: the chase and flee policies apply the env's mask rule (range, live prey) to the states
    themselves, so an episode with prey dying on the way takes the same actions and rewards as with dense masks."""
    kwargs = dict(num_envs=4, n_predators=6, n_prey=6, area_size=60.0, episode_length=30, seed=3)
    rollouts = {}
    for masks in ("dense", "none"):
        env = PredatorPreyEnv(masks=masks, **kwargs)
        policy = TensorDictSequential(ChaseNearestPredator(area_size=60.0), FleeNearestPrey(area_size=60.0))
        rollouts[masks] = env.rollout(30, policy, break_when_any_done=False)
    dense, none = rollouts["dense"], rollouts["none"]
    assert ("predator", "obs_mask", "prey") not in none.keys(True)
    assert not dense["next", "prey", "alive"][:, -1].all()  # some prey were caught, so the alive rule is exercised
    for key in (("predator", "action"), ("prey", "action"), ("next", "predator", "reward"), ("next", "prey", "reward")):
        assert torch.equal(dense[key], none[key]), key


def test_greedy_without_masks_acts_as_with_them():
    """The neighbour-list path (env.masks=none) gives the dense path's terms and actions on the same states: a dense
    rollout's states read once with their masks and once without."""
    env = UAVReconEnv(num_envs=6, n_uavs=16, n_pois=60, area_size=70.0, episode_length=12, masks="dense", seed=3)
    greedy = GreedyCoveragePolicy(area_size=70.0)
    ro = env.rollout(12, greedy, break_when_any_done=False).reshape(-1)
    masks = [("uav", "obs_mask", "poi"), ("uav", "obs_mask", "uav"), ("uav", "comm_mask", "uav")]
    bare = ro.exclude(*masks, ("uav", "action"))
    pos, poi = ro["uav", "state"][..., :2], ro["poi", "state"]
    eye = torch.eye(16, dtype=torch.bool)
    dense = greedy._dense_terms(pos, poi, ro["uav", "obs_mask", "poi"], ro["uav", "comm_mask", "uav"] & ~eye)
    sparse = greedy._sparse_terms(pos, poi)
    for d, s in zip(dense[:4], sparse):
        torch.testing.assert_close(s, d, rtol=1e-5, atol=1e-5)
    assert sparse[1].any() and (~sparse[1]).any() and sparse[2].abs().sum() > 0  # both cases occur
    assert torch.equal(greedy(bare)["uav", "action"], ro["uav", "action"])


def test_greedy_without_masks_runs_in_an_env_that_emits_none():
    env = UAVReconEnv(num_envs=2, n_uavs=8, n_pois=30, area_size=50.0, episode_length=5, masks="none", seed=0)
    ro = env.rollout(5, GreedyCoveragePolicy(area_size=50.0))
    assert ro["uav", "action"].shape == (2, 5, 8) and ("uav", "obs_mask", "poi") not in ro.keys(True)
    with pytest.raises(ValueError, match="team-memory greedy heuristic reads the dense masks"):
        env.rollout(2, TeamMemoryGreedyPolicy(area_size=50.0))


def test_predator_prey_heuristics_act_the_same_with_and_without_masks():
    """Without masks (env.masks=none) chase-nearest and flee-nearest find the nearest seen entity from neighbour
    lists; their actions equal those from the env's dense masks over an episode, dead prey and a tie included."""
    from torchrl_hgat.heuristics import predator_prey_heuristic

    kw = dict(num_envs=4, n_predators=7, n_prey=9, area_size=80.0, seed=5)
    dense, none = PredatorPreyEnv(masks="dense", **kw), PredatorPreyEnv(masks="none", **kw)
    start = dense.reset().select(("predator", "state"), ("prey", "state"), ("prey", "alive"))
    start["prey", "alive"][0, 2] = start["prey", "alive"][3, 0] = False
    start["prey", "state"][1, 3, :2] = start["predator", "state"][1, 0, :2] + torch.tensor([5.0, 0.0])
    start["prey", "state"][1, 4, :2] = start["predator", "state"][1, 0, :2] - torch.tensor([5.0, 0.0])  # a tie
    td_d, td_n = dense.reset(start.clone(), set_state=True), none.reset(start.clone(), set_state=True)
    assert ("predator", "obs_mask", "prey") not in td_n.keys(True)
    policy = TensorDictSequential(predator_prey_heuristic("predator", dense), predator_prey_heuristic("prey", dense))
    for _ in range(8):
        td_d, td_n = policy(td_d), policy(td_n)
        for group in ("predator", "prey"):
            assert torch.equal(td_d[group, "action"], td_n[group, "action"])
        td_d, td_n = dense.step_mdp(dense.step(td_d)), none.step_mdp(none.step(td_n))


def test_nearest_in_range_picks_the_first_of_equally_near_and_skips_the_dead():
    from torchrl_hgat.heuristics import nearest_in_range

    pos = torch.tensor([[[0.0, 0.0], [50.0, 50.0], [10.0, 0.0]]])
    other = torch.tensor([[[3.0, 0.0], [-3.0, 0.0], [0.0, 2.0], [10.0, 1.0]]])
    index, seen = nearest_in_range(pos, other, 5.0)
    assert index.tolist() == [[2, 0, 3]] and seen.tolist() == [[True, False, True]]
    index, seen = nearest_in_range(pos, other, 5.0, live_other=torch.tensor([[True, True, False, False]]))
    assert index.tolist() == [[0, 0, 0]] and seen.tolist() == [[True, False, False]]
    index, seen = nearest_in_range(pos, other, 5.0, live=torch.tensor([[False, True, True]]))
    assert index.tolist() == [[0, 0, 3]] and seen.tolist() == [[False, False, True]]
