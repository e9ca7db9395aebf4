"""benchmarks/predator_search.py: what blind predators do, on a hand-built rollout."""
import importlib.util
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

SPEC = importlib.util.spec_from_file_location("predator_search",
                                              Path(__file__).parents[1] / "benchmarks" / "predator_search.py")
ps = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(ps)


def test_blind_stats_of_a_hand_built_rollout():
    # 1 world, 2 steps, 2 predators, 1 prey in a 100-wide area. Predator 0 sees the prey at step 0 only;
    # predator 1 never does. Blind: (t0, p1), (t1, p0), (t1, p1).
    mask = torch.tensor([[[[True], [False]], [[False], [False]]]])                 # [1, 2, 2, 1]
    action = torch.tensor([[[4, 0], [3, 0]]])                                       # [1, 2, 2]
    state = torch.tensor([[[[50.0, 50.0, 0.0, 0.0], [98.0, 50.0, 6.0, 8.0]],        # (t0, p1): east wall, speed 10
                           [[50.0, 3.0, 0.0, -4.0], [40.0, 60.0, 0.0, 0.0]]]])      # (t1, p0): near the south wall
    td = TensorDict({("predator", "obs_mask", "prey"): mask, ("predator", "action"): action,
                     ("next", "predator", "state"): state}, batch_size=[1, 2])
    stats = ps.blind_stats(td, area_size=100.0)
    assert stats["blind_fraction"] == pytest.approx(3 / 4)
    assert stats["action_shares"] == pytest.approx({"+x": 2 / 3, "-x": 0.0, "+y": 0.0, "-y": 1 / 3, "none": 0.0})
    assert stats["speed"] == pytest.approx((10.0 + 4.0 + 0.0) / 3)
    assert stats["near_wall"] == pytest.approx(2 / 3)
