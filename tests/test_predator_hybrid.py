"""benchmarks/predator_hybrid.py: the per-predator switch between two controllers and the first episode's metrics,
on hand-built inputs."""
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModuleBase

from benchmarks import predator_hybrid as ph


class Constant(TensorDictModuleBase):
    """Writes the same action for every predator, and a mark that it ran."""

    def __init__(self, action: int, mark: str):
        super().__init__()
        self.action, self.mark = action, mark
        self.in_keys, self.out_keys = [("predator", "state")], [("predator", "action"), self.mark]

    def forward(self, td):
        td.set(("predator", "action"), torch.full(td.get(("predator", "state")).shape[:-1], self.action))
        td.set(self.mark, torch.ones(td.batch_size, dtype=torch.bool))
        return td


def test_sight_switch_takes_each_predators_action_from_what_it_sees():
    # 2 worlds, 3 predators, 2 prey: predator (0, 0) and (1, 2) observe a live prey, the rest are blind
    mask = torch.tensor([[[True, False], [False, False], [False, False]],
                         [[False, False], [False, False], [False, True]]])
    td = TensorDict({("predator", "state"): torch.zeros(2, 3, 4), ("predator", "obs_mask", "prey"): mask},
                    batch_size=[2])
    out = ph.SightSwitch(Constant(1, "sighted_ran"), Constant(3, "blind_ran"))(td)
    assert out.get(("predator", "action")).tolist() == [[1, 3, 3], [3, 3, 1]]
    assert out.get("sighted_ran").all() and out.get("blind_ran").all()  # both wrote their other keys


def test_first_episode_reads_each_worlds_first_end():
    # 2 worlds, 4 steps: world 0 ends at step 1 (S 0.5, all caught) then again at step 3; world 1 at step 3 (S 0)
    done = torch.tensor([[False, True, False, True], [False, False, False, True]]).unsqueeze(-1)
    score = torch.tensor([[0.0, 0.5, 0.0, 0.9], [0.0, 0.0, 0.0, 0.0]]).unsqueeze(-1)
    caught = torch.tensor([[0.5, 1.0, 0.0, 1.0], [0.0, 0.25, 0.5, 0.75]]).unsqueeze(-1)
    td = TensorDict({("next", "done"): done, ("next", "metrics", "score"): score,
                     ("next", "metrics", "caught"): caught}, batch_size=[2, 4])
    first = ph.first_episode(td)
    assert first["score"].tolist() == [0.5, 0.0] and first["caught"].tolist() == [1.0, 0.75]
    with pytest.raises(ValueError, match="did not end within the rollout"):
        ph.first_episode(td[:, :2])
