"""AgentMultiStep on a hand-made batch: windows stop at episode ends, deaths and the batch end."""
import pytest
import torch
from tensordict import TensorDict

from test_dqn_loss import setup
from torchrl_hgat.objectives import AgentMultiStep

G = 0.5


def batch():
    """Two worlds, four steps, two prey. World 0 is truncated at t=2. World 1 terminates at t=1 and its
    prey 1 dies at t=0. Rewards r[b, t, i] = 10·b + t + 0.1·i; next states carry their step t."""
    B, T, n = 2, 4, 2
    reward = (10.0 * torch.arange(B).view(B, 1, 1) + torch.arange(T).view(1, T, 1)
              + 0.1 * torch.arange(n).view(1, 1, n))
    terminated = torch.zeros(B, T, 1, dtype=torch.bool)
    terminated[1, 1] = True
    truncated = torch.zeros(B, T, 1, dtype=torch.bool)
    truncated[0, 2] = True
    alive = torch.ones(B, T, n, dtype=torch.bool)
    alive[1, :2, 1] = False  # next-alive: prey 1 of world 1 dies at step 0 (and is dead at step 1)
    next_state = torch.arange(T, dtype=torch.float).view(1, T, 1, 1).expand(B, T, n, 2).clone()
    nxt = TensorDict({"prey": TensorDict({"reward": reward.unsqueeze(-1), "alive": alive, "state": next_state},
                                         [B, T, n]),
                      "terminated": terminated, "truncated": truncated, "done": terminated | truncated}, [B, T])
    return TensorDict({"prey": TensorDict({"state": torch.zeros(B, T, n, 2)}, [B, T, n]), "next": nxt}, [B, T])


def test_two_step_returns_by_hand():
    out = AgentMultiStep(2, G, ["prey"])(batch())
    ret = out.get(("next", "prey", "reward")).squeeze(-1)
    disc = out.get(("next", "prey", "discount")).squeeze(-1)
    step = out.get(("next", "prey", "state"))[..., 0, 0]

    # World 0: windows (0,1), (1,2), (2) [truncated: bootstraps], (3) [batch end].
    r = lambda t, i, b=0: 10.0 * b + t + 0.1 * i  # noqa: E731
    for i in range(2):
        assert ret[0, :, i].tolist() == pytest.approx([r(0, i) + G * r(1, i), r(1, i) + G * r(2, i), r(2, i), r(3, i)])
        assert disc[0, :, i].tolist() == pytest.approx([G ** 2, G ** 2, G, G])
    assert step[0].tolist() == [1, 2, 2, 3]
    # World 1: the episode terminates at t=1, so windows (0,1) and (1) do not bootstrap; a new episode at t=2.
    assert ret[1, :, 0].tolist() == pytest.approx([r(0, 0, 1) + G * r(1, 0, 1), r(1, 0, 1),
                                                   r(2, 0, 1) + G * r(3, 0, 1), r(3, 0, 1)])
    assert disc[1, :, 0].tolist() == pytest.approx([0.0, 0.0, G ** 2, G])
    # Prey 1 dies at step 0: its window from t=0 holds that step only and does not bootstrap.
    assert ret[1, 0, 1].item() == pytest.approx(r(0, 1, 1))
    assert disc[1, :, 1].tolist() == pytest.approx([0.0, 0.0, G ** 2, G])
    assert step[1].tolist() == [1, 1, 3, 3]


def test_one_step_keeps_the_transitions():
    data = batch()
    out = AgentMultiStep(1, G, ["prey"])(data)
    assert torch.equal(out.get(("next", "prey", "reward")), data.get(("next", "prey", "reward")))
    assert torch.equal(out.get(("next", "prey", "state")), data.get(("next", "prey", "state")))
    alive = data.get(("next", "prey", "alive"))
    term = data.get(("next", "terminated")).expand_as(alive)
    assert torch.equal(out.get(("next", "prey", "discount")).squeeze(-1), G * (alive & ~term).float())


def test_the_loss_uses_the_discount():
    _, loss = setup(gamma=G, group="prey")
    td = TensorDict({"prey": TensorDict({"state": torch.tensor([[[1.0, 0.0]]]), "action": torch.tensor([[0]])}, [1, 1]),
                     "next": TensorDict({"prey": TensorDict({"state": torch.tensor([[[2.0, 0.0]]]),
                                                             "reward": torch.tensor([[[3.0]]]),
                                                             "discount": torch.tensor([[[0.125]]])}, [1, 1]),
                                         "terminated": torch.tensor([[False]])}, [1])}, [1])
    # Q = 1; y = 3 + 0.125 · max(2, 0, 2) = 3.25
    assert loss(td)["loss_qvalue"].item() == pytest.approx((3.25 - 1.0) ** 2)


def test_bad_arguments():
    with pytest.raises(ValueError, match="n_steps"):
        AgentMultiStep(0, G, ["prey"])
    with pytest.raises(ValueError, match="gamma"):
        AgentMultiStep(3, 1.5, ["prey"])
    with pytest.raises(ValueError, match="worlds, time"):
        AgentMultiStep(3, G, ["prey"])(batch().reshape(-1))
