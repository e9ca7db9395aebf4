"""RecurrentDQNLoss on hand-made batches: eq. 12–13, double DQN, dead agents, target updates."""
import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torchrl.objectives import HardUpdate

from torchrl_hgat.objectives import RecurrentDQNLoss


class LinearQ(TensorDictModule):
    """Q(s) = W s for group ``g``: a transparent network to check the loss formula by hand."""

    def __init__(self, group="uav", dim=2, n_actions=3):
        linear = torch.nn.Linear(dim, n_actions, bias=False)
        super().__init__(linear, in_keys=[(group, "state")], out_keys=[(group, "action_value")])
        self.group = group


def batch(state, action, reward, next_state, terminated, group="uav", alive=None, next_alive=None):
    """One-world-per-row transitions: state ``[B, n_a, d]``, action ``[B, n_a]``, reward ``[B, n_a]``."""
    B, n = action.shape
    cur = {"state": state, "action": action}
    nxt = {"state": next_state, "reward": reward.unsqueeze(-1)}
    if alive is not None:
        cur["alive"], nxt["alive"] = alive, next_alive
    return TensorDict({group: TensorDict(cur, [B, n]),
                       "next": TensorDict({group: TensorDict(nxt, [B, n]), "terminated": terminated}, [B])}, [B])


def setup(double=False, gamma=0.5, group="uav"):
    net = LinearQ(group)
    with torch.no_grad():
        net.module.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [1.0, 1.0]]))
    loss = RecurrentDQNLoss(net, gamma=gamma, double_dqn=double)
    return net, loss


def test_loss_equals_formula():
    _, loss = setup()
    # Target weights differ from online ones, so the target network is really the one used for y.
    with torch.no_grad():
        loss.target_value_network_params.flatten_keys()["module.weight"].copy_(
            torch.tensor([[2.0, 0.0], [0.0, 2.0], [0.0, 0.0]]))
    state = torch.tensor([[[1.0, 2.0], [3.0, -1.0]]])
    next_state = torch.tensor([[[1.0, 4.0], [-1.0, -2.0]]])
    td = batch(state, torch.tensor([[2, 0]]), torch.tensor([[1.0, -1.0]]), next_state, torch.tensor([[False]]))
    out = loss(td)
    q = torch.tensor([3.0, 3.0])  # agent 0: action 2 -> 1 + 2; agent 1: action 0 -> 3
    next_max = torch.tensor([8.0, 0.0])  # target: max(2, 8, 0); max(-2, -4, 0)
    y = torch.tensor([1.0, -1.0]) + 0.5 * next_max
    assert out["loss_qvalue"].item() == pytest.approx(((y - q) ** 2).mean().item())
    assert out["q_value"].item() == pytest.approx(3.0)
    assert out["td_error"].item() == pytest.approx((y - q).abs().mean().item())


def test_terminated_transitions_do_not_bootstrap():
    _, loss = setup()
    state = torch.tensor([[[1.0, 0.0]]])
    td = batch(state, torch.tensor([[0]]), torch.tensor([[2.0]]), torch.tensor([[[5.0, 5.0]]]), torch.tensor([[True]]))
    assert loss(td)["loss_qvalue"].item() == pytest.approx((2.0 - 1.0) ** 2)


def test_double_dqn_takes_argmax_from_online_network():
    _, loss = setup(double=True)
    with torch.no_grad():
        loss.target_value_network_params.flatten_keys()["module.weight"].copy_(
            torch.tensor([[5.0, 0.0], [0.0, 0.0], [0.0, 0.0]]))
    # Online next Q = (1, 0, 1)·s' picks action 0 for s' = (1, -3) -> target Q'(s', 0) = 5.
    td = batch(torch.tensor([[[1.0, 0.0]]]), torch.tensor([[0]]), torch.tensor([[0.0]]),
               torch.tensor([[[1.0, -3.0]]]), torch.tensor([[False]]))
    y = 0.5 * 5.0
    assert loss(td)["loss_qvalue"].item() == pytest.approx((y - 1.0) ** 2)


def test_dead_agents_contribute_no_loss_and_dying_is_terminal():
    _, loss = setup(group="prey")
    state = torch.tensor([[[1.0, 0.0], [100.0, 100.0], [0.0, 1.0]]])
    td = batch(state, torch.tensor([[0, 1, 1]]), torch.tensor([[0.0, 7.0, -10.0]]),
               torch.tensor([[[2.0, 0.0], [100.0, 100.0], [9.0, 9.0]]]), torch.tensor([[False]]), group="prey",
               alive=torch.tensor([[True, False, True]]), next_alive=torch.tensor([[True, False, False]]))
    # Agent 0: y = 0 + 0.5 * max(2, 0, 2) = 1, Q = 1. Agent 1 is dead. Agent 2 dies: y = -10, Q = 1.
    assert loss(td)["loss_qvalue"].item() == pytest.approx((0.0 + 121.0) / 2)


def test_gradients_reach_the_online_parameters_only_and_hard_update_copies():
    net, loss = setup()
    updater = HardUpdate(loss, value_network_update_interval=2)
    td = batch(torch.randn(4, 3, 2), torch.randint(0, 3, (4, 3)), torch.randn(4, 3), torch.randn(4, 3, 2),
               torch.zeros(4, 1, dtype=torch.bool))
    opt = torch.optim.SGD(loss.parameters(), lr=0.1)
    target = loss.target_value_network_params.flatten_keys()["module.weight"]
    before = target.clone()
    loss(td)["loss_qvalue"].backward()
    opt.step()
    online = loss.value_network_params.flatten_keys()["module.weight"]
    assert not torch.equal(online, before) and torch.equal(target, before)
    updater.step()
    assert torch.equal(target, before)
    updater.step()  # every 2nd call copies
    assert torch.equal(target, online)


def test_set_keys_and_bad_arguments():
    net, loss = setup()
    loss.set_keys(reward=("uav", "shaped_reward"))
    assert ("next", ("uav", "shaped_reward")) in loss.in_keys or ("next", "uav", "shaped_reward") in loss.in_keys
    with pytest.raises(ValueError, match="loss_function"):
        RecurrentDQNLoss(net, loss_function="huber")
    with pytest.raises(ValueError, match="gamma"):
        RecurrentDQNLoss(net, gamma=1.5)


def test_make_value_estimator_accepts_td0_and_gamma():
    from torchrl.objectives.utils import ValueEstimators

    from torchrl_hgat.objectives import HGATActorCriticLoss

    qnet = TensorDictModule(torch.nn.Linear(2, 3), in_keys=[("uav", "state")], out_keys=[("uav", "action_value")])
    actor = TensorDictModule(torch.nn.Linear(2, 3), in_keys=[("uav", "state")], out_keys=[("uav", "logits")])
    for loss in (RecurrentDQNLoss(qnet, "uav"), HGATActorCriticLoss(actor, qnet, "uav")):
        assert loss.make_value_estimator() is loss  # what TorchRL users call; must not raise
        loss.make_value_estimator(ValueEstimators.TD0, gamma=0.5)
        assert loss.gamma == 0.5
        with pytest.raises(NotImplementedError, match="TD\\(0\\)"):
            loss.make_value_estimator(ValueEstimators.GAE)
        with pytest.raises(ValueError, match="gamma"):
            loss.make_value_estimator(gamma=2.0)
