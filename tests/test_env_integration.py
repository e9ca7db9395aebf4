"""Both environments with TorchRL's machinery: rollout, TransformedEnv, Serial/ParallelEnv, Collector."""
from functools import partial

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv, SerialEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv

MAKERS = {
    "uav": partial(UAVReconEnv, num_envs=2, n_uavs=3, n_pois=6, episode_length=4, seed=0),
    "pp": partial(PredatorPreyEnv, num_envs=2, n_predators=2, n_prey=2, episode_length=4, seed=0),
}


@pytest.mark.parametrize("name", MAKERS)
def test_transformed_env_rollout_and_specs(name):
    env = TransformedEnv(MAKERS[name](), StepCounter())
    check_env_specs(env)
    roll = env.rollout(9, break_when_any_done=False)
    assert roll.shape == (2, 9)
    assert roll["next", "step_count"][0, :, 0].tolist() == [1, 2, 3, 4, 1, 2, 3, 4, 1]


@pytest.mark.parametrize("name", MAKERS)
def test_serial_env_stacks_worlds(name):
    env = SerialEnv(2, MAKERS[name])
    roll = env.rollout(5, break_when_any_done=False)
    assert roll.shape == (2, 2, 5)
    assert roll["next", "done"].sum() == 4  # every world ends once at step 4


def test_parallel_env_matches_serial():
    serial = SerialEnv(2, MAKERS["uav"])
    parallel = ParallelEnv(2, MAKERS["uav"], mp_start_method="fork")
    try:
        for env in (serial, parallel):
            env.set_seed(7)
        torch.manual_seed(0)
        a = serial.rollout(3, break_when_any_done=False)
        torch.manual_seed(0)
        b = parallel.rollout(3, break_when_any_done=False)
        assert torch.allclose(a[("poi", "state")], b[("poi", "state")])
        assert torch.allclose(a["next", "uav", "reward"], b["next", "uav", "reward"])
    finally:
        parallel.close()


@pytest.mark.parametrize("name", MAKERS)
def test_collector_runs_and_resets_finished_worlds(name):
    env = MAKERS[name]()
    collector = Collector(env, policy=None, frames_per_batch=2 * 6, total_frames=2 * 12)
    batches = list(collector)
    collector.shutdown()
    assert len(batches) == 2 and batches[0].shape == (2, 6)
    data = torch.cat(batches, 1)
    # Step counts restart after every end: the metrics at each episode's first step are of one timeslot.
    done = data["next", "done"][..., 0]
    assert done.any()
    ends = done.nonzero()
    for world, t in ends.tolist():
        if t + 1 < data.shape[1]:
            key = ("metrics", "energy") if name == "uav" else ("metrics", "score")
            assert (data[world, t + 1][key] == 0).all()
