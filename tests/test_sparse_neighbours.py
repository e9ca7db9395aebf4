"""env.masks for predator–prey and VMAS entity envs: neighbour lists rebuilt from the states."""
import importlib.util
import re

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.envs import PredatorPreyEnv
from torchrl_hgat.envs.neighbours import edges_to_mask
from torchrl_hgat.modules import HGATQNet

HAS_VMAS = importlib.util.find_spec("vmas") is not None
needs_vmas = pytest.mark.skipif(not HAS_VMAS, reason="vmas is not installed (pip install -e '.[vmas]')")
MODES = "('auto', 'dense', 'none')"


def assert_rule_gives_masks(rule, none_td, dense_td):
    """The rule's edges on ``none_td`` (``[B]`` worlds, no masks) are exactly the masks of ``dense_td``."""
    assert not [k for k in none_td.keys(True, True) if "mask" in str(k)]
    edges = rule({k: none_td[k] for k in rule.in_keys})
    for key in rule.mask_keys:
        mask = dense_td[key]
        assert torch.equal(edges_to_mask(edges[key], *mask.shape), mask), key


def pp_world(masks, alive=(True, True, False, True)):
    """One predator–prey world placed by hand: 2 predators, 4 prey (prey 2 dead; prey 3 at exactly obs_range of
    predator 0, so unseen), obs 30, comm 40."""
    env = PredatorPreyEnv(num_envs=1, n_predators=2, n_prey=4, obs_range=30.0, comm_range=40.0, masks=masks, seed=0)
    pred = torch.tensor([[[10.0, 10.0, 0, 0], [50.0, 50.0, 0, 0]]])
    prey = torch.tensor([[[20.0, 10.0, 0, 0], [70.0, 65.0, 0, 0], [50.0, 75.0, 0, 0], [40.0, 10.0, 0, 0]]])
    td = TensorDict({"predator": TensorDict({"state": pred}, batch_size=(1, 2)),
                     "prey": TensorDict({"state": prey, "alive": torch.tensor([alive])}, batch_size=(1, 4))},
                    batch_size=[1])
    return env, env.reset(td, set_state=True)


def test_predator_prey_rule_gives_the_dense_masks_at_known_positions():
    (dense, td_d), (none, td_n) = pp_world("dense"), pp_world("none")
    assert (dense.masks, none.masks) == ("dense", "none")
    assert td_d["predator", "obs_mask", "prey"].tolist() == [[[True, False, False, False], [False, True, False, False]]]
    assert td_d["prey", "comm_mask", "prey"].tolist() == [[[True, False, False, True], [False, True, False, False],
                                                           [False] * 4, [True, False, False, True]]]
    assert_rule_gives_masks(none.neighbour_rule(), td_n, td_d)


def test_predator_prey_without_masks_steps_as_with_them_and_the_rule_follows():
    """Same seed and actions: states, rewards, alive, done bit-identical; the rule's edges = the masks at every step."""
    kw = dict(num_envs=3, n_predators=6, n_prey=7, area_size=60.0, seed=1)
    check_env_specs(PredatorPreyEnv(masks="none", **kw))  # the specs hold no masks either
    dense, none = PredatorPreyEnv(masks="dense", **kw), PredatorPreyEnv(masks="none", **kw)
    gen = torch.Generator().manual_seed(0)
    td_d, td_n, rule = dense.reset(), none.reset(), none.neighbour_rule()
    eliminated = 0
    for _ in range(12):
        for a, n in (("predator", 6), ("prey", 7)):
            td_d[a, "action"] = td_n[a, "action"] = torch.randint(0, 5, (3, n), generator=gen)
        td_d, td_n = dense.step(td_d)["next"], none.step(td_n)["next"]
        for key in td_n.keys(True, True):
            assert torch.equal(td_n[key], td_d[key]), key
        assert_rule_gives_masks(rule, td_n, td_d)
        eliminated = int((~td_n["prey", "alive"]).sum())
    assert eliminated > 0  # the alive flags were exercised


@pytest.mark.parametrize("scenario, kwargs", [
    ("discovery", dict(n_agents=4, n_targets=6, targets_respawn=False, agents_per_target=1, covering_range=0.4,
                       obs_range=0.6, comm_range=0.8)),
    ("navigation", dict(n_agents=3)),  # infinite ranges: everyone observes and hears everyone
])
@needs_vmas
def test_vmas_rule_gives_the_dense_masks(scenario, kwargs):
    from torchrl_hgat.envs import VmasEntityEnv

    def run(masks):  # VMAS draws from torch's global RNG: build and step one env after the other
        env = VmasEntityEnv(scenario, num_envs=3, seed=0, max_steps=50, masks=masks, **kwargs)
        gen, td, out = torch.Generator().manual_seed(0), env.reset(), []
        for _ in range(15):
            for a, names in env.group_map.items():
                td[a, "action"] = torch.randint(0, 5, (3, len(names)), generator=gen)
            td = env.step(td)["next"]
            out.append(td)
        return env, out

    (dense, out_d), (none, out_n) = run("dense"), run("none")
    assert (dense.masks, none.masks) == ("dense", "none")
    check_env_specs(none)
    for td_d, td_n in zip(out_d, out_n):
        for key in td_d.keys(True, True):
            if "mask" not in str(key):
                assert torch.equal(td_n[key], td_d[key]), key
        assert_rule_gives_masks(none.neighbour_rule(), td_n, td_d)
    if scenario == "discovery":  # covered targets left the world and were observed by nobody after
        assert not bool(out_n[-1]["target", "alive"].all())


def _same_outputs(dense_env, none_env, td_d, td_n):
    for group in dense_env.group_map:
        torch.manual_seed(0)
        net_d = HGATQNet.from_env(dense_env, group=group, hidden=32, heads=4)
        net_n = HGATQNet.from_env(none_env, group=group, hidden=32, heads=4)  # rebuilds the neighbour lists
        assert net_n.sparse and not net_d.sparse
        net_n.load_state_dict(net_d.state_dict())
        torch.testing.assert_close(net_n(td_n.clone())[group, "action_value"],
                                   net_d(td_d.clone())[group, "action_value"], atol=1e-5, rtol=0)


def test_hgat_q_network_gives_the_same_outputs_with_and_without_masks_predator_prey():
    kw = dict(num_envs=3, n_predators=5, n_prey=6, area_size=60.0, seed=2)
    dense, none = PredatorPreyEnv(masks="dense", **kw), PredatorPreyEnv(masks="none", **kw)
    start = dense.reset().select(("predator", "state"), ("prey", "state"), ("prey", "alive"))
    start["prey", "alive"][0, 1] = start["prey", "alive"][2, 4] = False  # dead prey, in no mask
    td_d, td_n = dense.reset(start.clone(), set_state=True), none.reset(start.clone(), set_state=True)
    _same_outputs(dense, none, td_d, td_n)


@pytest.mark.parametrize("frame", ["absolute", "egocentric"])
def test_sparse_networks_edge_kernels_give_the_same_outputs_and_gradients(frame):
    """An HGAT-VB network on rebuilt neighbour lists with its layers' edge kernel set to the gathers and to the CSR
    products, dead prey included: in float64 the same action values and parameter gradients to 1e-10; in fp32 each
    kernel within 1e-4 of a tensor's largest entry of the float64 values (fp32's rounding of sums over many edges,
    which differs between CPU kinds, reaches 2e-5 of it for the gathers)."""
    from torchrl_hgat.modules.hgat import HGATLayer

    env = PredatorPreyEnv(num_envs=3, n_predators=6, n_prey=5, area_size=70.0, masks="none", seed=4)
    td = env.reset()
    td["prey", "alive"][1, 2] = False
    torch.manual_seed(0)
    net = HGATQNet.from_env(env, group="predator", hidden=32, heads=4, frame=frame)
    assert net.sparse
    results = {}
    for dtype in (torch.float32, torch.float64):
        net, data = net.to(dtype), td.apply(lambda x: x.to(dtype) if x.is_floating_point() else x)
        for impl in ("gather", "csr"):
            for layer in net.modules():
                if isinstance(layer, HGATLayer):
                    layer.edge_impl = impl
            net.zero_grad()
            values = net(data.clone())["predator", "action_value"]
            (values * torch.linspace(-1, 1, values.numel()).reshape(values.shape)).sum().backward()
            results[impl, dtype] = [values.detach(), *(p.grad.clone() for p in net.parameters())]
    exact = results["gather", torch.float64]
    for csr, gather in zip(results["csr", torch.float64], exact):
        torch.testing.assert_close(csr, gather, atol=1e-10, rtol=0)
    for impl in ("gather", "csr"):
        for fp32, reference in zip(results[impl, torch.float32], exact):
            scale = reference.abs().max().item()
            torch.testing.assert_close(fp32.double(), reference.double(), atol=1e-4 * scale, rtol=0)


@needs_vmas
def test_hgat_q_network_gives_the_same_outputs_with_and_without_masks_vmas():
    from torchrl_hgat.envs import VmasEntityEnv

    kw = dict(num_envs=3, seed=0, n_agents=4, n_targets=5, obs_range=0.6, comm_range=0.8)
    dense = VmasEntityEnv("discovery", masks="dense", **kw)
    td_d = dense.reset()
    none = VmasEntityEnv("discovery", masks="none", **kw)
    td_n = none.reset()
    assert torch.equal(td_n["agent", "state"], td_d["agent", "state"])
    _same_outputs(dense, none, td_d, td_n)


@pytest.mark.parametrize("algo", ["hgat_vb", "hgat_ac"])
def test_predator_prey_losses_on_rebuilt_neighbours_equal_those_on_stored_masks(algo):
    """The replay of a masks="none" world holds states and alive flags only; both groups' losses equal dense's."""
    from torchrl_hgat.algorithms import get_algorithm

    losses = {}
    for masks in ("dense", "none"):
        cfg = parse_overrides([f"algo={algo}", "env=predator_prey", f"env.masks={masks}", "env.n_predators=3",
                               "env.n_prey=4", "env.area_size=40", "env.num_envs=4", "model.hidden=16",
                               "model.dtype=fp32"])
        algorithm = get_algorithm(cfg)
        torch.manual_seed(0)
        nets = algorithm.build_networks(cfg.env.make(num_envs=1))
        env = algorithm.make_env(nets, seed=0)
        torch.manual_seed(1)
        with torch.no_grad():
            data = env.rollout(6, algorithm.collection_policy(nets, 0.5), break_when_any_done=False).reshape(-1)
        assert any("mask" in str(k) for k in data.keys(True, True)) == (masks == "dense")
        losses[masks] = {(g, k): v.detach() for g in nets
                         for k, v in algorithm.make_loss(g, nets[g])(data).items() if k.startswith("loss_")}
    assert losses["none"].keys() == losses["dense"].keys()
    for key, value in losses["dense"].items():
        torch.testing.assert_close(losses["none"][key], value, atol=1e-5, rtol=1e-5, msg=str(key))


def test_a_thousand_predators_and_prey_step_without_any_mask(monkeypatch):
    """1,000 v 1,000 in one world (masks="none" by auto): 3 greedy steps of HGAT Q-networks of both groups, with
    the dense distance matrix of the env and the dense mask of the networks made to fail if anything built them."""
    import torchrl_hgat.envs._common as common
    import torchrl_hgat.modules.networks as networks

    def refuse(*args, **kwargs):
        raise AssertionError("a dense [n_a, n_g] matrix was built")

    n = 1000
    env = PredatorPreyEnv(num_envs=1, n_predators=n, n_prey=n, area_size=1000.0, seed=0)
    assert env.masks == "none"
    nets = [HGATQNet.from_env(env, group=g, hidden=16, heads=2) for g in env.group_map]
    monkeypatch.setattr(common, "squared_distance", refuse)
    monkeypatch.setattr(networks, "edges_to_mask", refuse)
    td = env.reset()
    with torch.no_grad():
        for _ in range(3):
            for net in nets:
                td[net.group, "action"] = net(td)[net.group, "action_value"].argmax(-1)
            td = env.step(td)["next"]
    assert not [k for k in td.keys(True, True) if "mask" in str(k)]
    assert td["prey", "state"].shape == (1, n, 4) and td["predator", "reward"].shape == (1, n, 1)


def test_auto_is_dense_at_todays_sizes_and_none_above_the_threshold():
    assert PredatorPreyEnv().masks == "dense"
    assert parse_overrides(["env=predator_prey"]).env.make(num_envs=1).masks == "dense"
    assert PredatorPreyEnv(n_predators=256, n_prey=256).masks == "dense"  # (P + Q)^2 = 2^18
    assert PredatorPreyEnv(n_predators=256, n_prey=257).masks == "none"
    assert PredatorPreyEnv(n_predators=5, n_prey=5, masks="none").masks == "none"


@needs_vmas
def test_vmas_auto_is_dense_at_todays_sizes():
    assert parse_overrides(["env=vmas"]).env.make(num_envs=1, seed=0).masks == "dense"
    assert parse_overrides(["env=vmas", "env.masks=none"]).env.make(num_envs=1, seed=0).masks == "none"


@pytest.mark.parametrize("env", ["predator_prey", pytest.param("vmas", marks=needs_vmas)])
def test_a_bad_masks_value_is_refused_naming_it(env):
    with pytest.raises(ConfigError, match=re.escape(f"env.masks must be one of {MODES}, got 'sparse'")):
        parse_overrides([f"env={env}", "env.masks=sparse"])
    with pytest.raises(ValueError, match=re.escape(f"masks must be one of {MODES}, got 'sparse'")):
        if env == "vmas":
            from torchrl_hgat.envs import VmasEntityEnv

            VmasEntityEnv("discovery", num_envs=1, seed=0, masks="sparse")
        else:
            PredatorPreyEnv(masks="sparse")
