"""Property tests of both environments at random sizes, ranges and seeds (hypothesis; no example database).

Every observation of a short random rollout with auto-reset is checked against the rules of docs/contract.md §2–6,
recomputed independently from the emitted states: masks equal the distance rule (in float64; pairs within a
relative 1e-5 of a range are left out), alive agents have self-loops, masks the rules make symmetric are,
dead prey are in no mask, agents stay in the area under their max speed, metrics lie in [0, 1]; specs pass
``check_env_specs``; a seed reproduces a run.
"""
import tempfile

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir
from torchrl.envs.utils import check_env_specs

from torchrl_hgat.envs import N_ACTIONS, PredatorPreyEnv, UAVReconEnv

# Even without a database, hypothesis caches the constants it reads from the source (at collection, under
# ./.hypothesis): keep that cache in a temporary directory, removed at exit, so the run writes nothing here.
_HYPOTHESIS_HOME = tempfile.TemporaryDirectory(prefix="hypothesis-")
set_hypothesis_home_dir(_HYPOTHESIS_HOME.name)

SETTINGS = settings(max_examples=25, deadline=None, database=None)
BOUNDARY_RTOL = 1e-5
METRIC_TOL = 1e-6


def length(low: float, high: float):
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


UAV_KWARGS = st.fixed_dictionaries({
    "num_envs": st.integers(1, 4), "n_uavs": st.integers(1, 9), "n_pois": st.integers(1, 13),
    "area_size": length(5.0, 300.0), "recon_range": length(0.5, 60.0), "obs_range": length(0.5, 120.0),
    "comm_range": length(0.5, 200.0), "max_speed": length(0.5, 20.0), "acc": length(0.1, 25.0),
    "episode_length": st.integers(1, 5), "poi_distribution": st.sampled_from(["uniform", "clustered"]),
    "seed": st.integers(0, 2**31 - 1)})
PP_KWARGS = st.fixed_dictionaries({
    "num_envs": st.integers(1, 4), "n_predators": st.integers(1, 7), "n_prey": st.integers(1, 7),
    "area_size": length(5.0, 200.0), "attack_range": length(0.5, 40.0), "obs_range": length(0.5, 150.0),
    "comm_range": length(0.5, 200.0), "predator_max_speed": length(0.5, 20.0),
    "prey_max_speed": length(0.5, 25.0), "episode_length": st.integers(1, 5), "seed": st.integers(0, 2**31 - 1)})
CASES = [(UAVReconEnv, UAV_KWARGS), (PredatorPreyEnv, PP_KWARGS)]
IDS = ["uav_recon", "predator_prey"]


def observations(env, steps: int, seed: int) -> list:
    """The reset observation, then each step's ``"next"`` and the observation after auto-reset, for ``steps``
    steps of uniform random actions drawn from ``seed``."""
    gen = torch.Generator().manual_seed(seed)
    td = env.reset()
    out = [td.clone()]
    for _ in range(steps):
        for key in env.action_keys:
            td[key] = torch.randint(0, N_ACTIONS, env.full_action_spec[key].shape, generator=gen)
        step, td = env.step_and_maybe_reset(td)
        out += [step["next"], td.clone()]
    return out


def assert_rule(mask: torch.Tensor, a: torch.Tensor, b: torch.Tensor, radius: float, keep=None) -> None:
    """``mask`` ``[B, n, m]`` equals ``|a_i - b_j| < radius`` (and ``keep``), positions ``[B, n, 2]``, ``[B, m, 2]``."""
    d = torch.cdist(a.double(), b.double(), compute_mode="donot_use_mm_for_euclid_dist")
    expected = d < radius if keep is None else (d < radius) & keep
    decidable = (d - radius).abs() > BOUNDARY_RTOL * radius
    assert torch.equal(mask & decidable, expected & decidable)


def assert_metrics_in_unit_interval(td) -> None:
    for value in td["metrics"].values():
        assert bool(((value >= -METRIC_TOL) & (value <= 1 + METRIC_TOL)).all())


def assert_in_area_under_max_speed(state: torch.Tensor, area_size: float, max_speed: float) -> None:
    """Agent states ``[B, n, 4]`` lie in ``[0, area_size]²`` with ``|v| <= max_speed`` (float32 rounding aside)."""
    assert bool(((state[..., :2] >= 0) & (state[..., :2] <= area_size)).all())
    assert bool((state[..., 2:].norm(dim=-1) <= max_speed * (1 + 1e-5)).all())


def diagonal(mask: torch.Tensor) -> torch.Tensor:
    return mask.diagonal(dim1=-2, dim2=-1)


@pytest.mark.parametrize("make, kwargs", CASES, ids=IDS)
@SETTINGS
@given(data=st.data())
def test_check_env_specs_passes(make, kwargs, data):
    check_env_specs(make(**data.draw(kwargs)))


@SETTINGS
@given(kwargs=UAV_KWARGS, action_seed=st.integers(0, 2**31 - 1))
def test_uav_masks_follow_the_distance_rule(kwargs, action_seed):
    env = UAVReconEnv(**kwargs)
    for td in observations(env, 6, action_seed):
        pos, poi = td["uav", "state"][..., :2], td["poi", "state"]
        obs, comm = td["uav", "obs_mask", "uav"], td["uav", "comm_mask", "uav"]
        assert_rule(obs, pos, pos, env.obs_range)
        assert_rule(td["uav", "obs_mask", "poi"], pos, poi, env.obs_range)
        assert_rule(comm, pos, pos, env.comm_range)
        assert diagonal(obs).all() and diagonal(comm).all()
        assert torch.equal(obs, obs.mT) and torch.equal(comm, comm.mT)
        assert_in_area_under_max_speed(td["uav", "state"], env.area_size, env.max_speed)
        assert_metrics_in_unit_interval(td)


@SETTINGS
@given(kwargs=PP_KWARGS, action_seed=st.integers(0, 2**31 - 1))
def test_predator_prey_masks_follow_the_distance_rule(kwargs, action_seed):
    env = PredatorPreyEnv(**kwargs)
    P = env.n_predators
    for td in observations(env, 6, action_seed):
        pred, prey, alive = td["predator", "state"][..., :2], td["prey", "state"][..., :2], td["prey", "alive"]
        both = alive.unsqueeze(-1) & alive.unsqueeze(-2)
        sees_prey, sees_pred = td["predator", "obs_mask", "prey"], td["prey", "obs_mask", "predator"]
        pred_comm, prey_comm = td["predator", "comm_mask", "predator"], td["prey", "comm_mask", "prey"]
        assert_rule(sees_prey, pred, prey, env.obs_range, alive.unsqueeze(-2))
        assert_rule(sees_pred, prey, pred, env.obs_range, alive.unsqueeze(-1))
        assert_rule(pred_comm, pred, pred, env.comm_range)
        assert_rule(prey_comm, prey, prey, env.comm_range, both)
        assert torch.equal(td["predator", "obs_mask", "predator"], torch.eye(P, dtype=torch.bool).expand_as(pred_comm))
        assert torch.equal(td["prey", "obs_mask", "prey"], torch.diag_embed(alive))
        assert diagonal(pred_comm).all() and torch.equal(diagonal(prey_comm), alive)
        assert torch.equal(pred_comm, pred_comm.mT) and torch.equal(prey_comm, prey_comm.mT)
        assert torch.equal(sees_prey, sees_pred.mT)
        dead = ~alive
        assert not (sees_pred & dead.unsqueeze(-1)).any() and not (sees_prey & dead.unsqueeze(-2)).any()
        assert not (prey_comm & ~both).any()
        assert (td["prey", "state"][..., 2:][dead] == 0).all()
        assert_in_area_under_max_speed(td["predator", "state"], env.area_size, env.predator_max_speed)
        assert_in_area_under_max_speed(td["prey", "state"], env.area_size, env.prey_max_speed)
        assert_metrics_in_unit_interval(td)


@pytest.mark.parametrize("make, kwargs", CASES, ids=IDS)
@SETTINGS
@given(data=st.data(), action_seed=st.integers(0, 2**31 - 1))
def test_a_seed_reproduces_the_run(make, kwargs, data, action_seed):
    kwargs = data.draw(kwargs)
    first, second = make(**kwargs), make(**kwargs)
    run = observations(first, 4, action_seed)
    for a, b in zip(run, observations(second, 4, action_seed)):
        assert (a == b).all()
    first.set_seed(kwargs["seed"])
    assert (first.reset() == run[0]).all()
