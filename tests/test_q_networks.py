"""The Q-networks of the Q-learning algorithms (``torchrl_hgat/algorithms/q_networks.py``): the dueling head's
arithmetic, where it goes, and its refusals."""
import math

import pytest
import torch

from torchrl_hgat.algorithms.q_networks import DuelingHead
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import check_config

SMALL = ["env.n_uavs=3", "env.n_pois=5", "model.hidden=16", "model.dtype=fp32"]


def test_dueling_head_is_value_plus_centred_advantage():
    head = DuelingHead(2, 3)
    with torch.no_grad():
        head.value.weight.copy_(torch.tensor([[1.0, 0.0]]))
        head.value.bias.fill_(0.5)
        head.advantage.weight.copy_(torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]]))
        head.advantage.bias.zero_()
    q = head(torch.tensor([[2.0, 4.0]]))
    # V = 2.5, A = (2, 4, 0), mean A = 2 -> Q = (2.5, 4.5, 0.5)
    torch.testing.assert_close(q, torch.tensor([[2.5, 4.5, 0.5]]))


@pytest.mark.parametrize("args,head", [(["algo=hgat_vb"], "core.recurrent.head"), (["algo=dgn"], "q_head"),
                                       (["algo=dqn", "model=hgat"], "core.recurrent.head")])
def test_dueling_replaces_the_last_layer_and_trains(args, head):
    torch.manual_seed(0)
    cfg = parse_overrides([*args, "algo.dueling=true", *SMALL])
    algorithm = check_config(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    assert isinstance(nets["uav"].get_submodule(head), DuelingHead)
    env = algorithm.make_env(nets, num_envs=2, seed=0)
    batch = env.rollout(4, algorithm.collection_policy(nets, 0.5), break_when_any_done=False).reshape(-1)
    loss = algorithm.make_loss("uav", nets["uav"])
    value = loss(batch)["loss_qvalue"]
    value.backward()
    grads = [p.grad for p in nets["uav"].get_submodule(head).parameters()]
    assert math.isfinite(value.item()) and all(g is not None and g.abs().sum() > 0 for g in grads)


@pytest.mark.parametrize("args,message", [
    (["algo=dqn"], r"algo.dueling=true: the dueling head exists for model=hgat\|dgn; algo=dqn model=auto trains the "
                   r"mlp Q-network"),
    (["algo=hgat_vb", "model=mlp"], r"algo=hgat_vb model=mlp trains the mlp Q-network"),
    (["algo=qmix"], r"algo.dueling=true: qmix's agent network is the MLP, which has no dueling head")])
def test_dueling_without_a_dueling_network_is_refused(args, message):
    with pytest.raises(ValueError, match=message):
        check_config(parse_overrides([*args, "algo.dueling=true", *SMALL]))
