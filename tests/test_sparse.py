"""The sparse path: neighbour lists from a cell list, edge attention, envs without masks."""
import subprocess
import sys
import textwrap

import pytest
import torch

from torchrl_hgat.envs import UAVReconEnv, squared_distance
from torchrl_hgat.envs.neighbours import edges_to_mask, mask_to_edges, radius_edges
from torchrl_hgat.modules import HGATActor, HGATQNet
from torchrl_hgat.modules.hgat import edge_attention, masked_attention


@pytest.mark.parametrize("B,n,m,side,radius", [(3, 7, 11, 50.0, 15.0), (2, 20, 120, 200.0, 15.0),
                                                (4, 5, 5, 10.0, 100.0), (1, 1, 1, 5.0, 1.0), (2, 33, 1, 80.0, 7.5)])
def test_radius_edges_equal_the_dense_mask(B, n, m, side, radius):
    gen = torch.Generator().manual_seed(B * 100 + n)
    a, b = torch.rand(B, n, 2, generator=gen) * side, torch.rand(B, m, 2, generator=gen) * side
    edges = radius_edges(a, b, radius)
    assert torch.equal(edges_to_mask(edges, B, n, m), squared_distance(a, b) < radius * radius)
    assert len(edges) == int((squared_distance(a, b) < radius * radius).sum())  # each pair once


def test_radius_edges_are_strict_and_handle_negative_coordinates():
    a = torch.tensor([[[0.0, 0.0], [-5.0, -5.0]]])
    b = torch.tensor([[[3.0, 4.0], [2.9, 4.0], [-5.0, -5.0]]])  # |a0 - b0| = 5 exactly: out at radius 5
    mask = edges_to_mask(radius_edges(a, b, 5.0), 1, 2, 3)
    assert mask.tolist() == [[[False, True, False], [False, False, True]]]


def test_mask_to_edges_round_trip():
    mask = torch.rand(3, 4, 6, generator=torch.Generator().manual_seed(0)) < 0.4
    assert torch.equal(edges_to_mask(mask_to_edges(mask), 3, 4, 6), mask)


def test_edge_attention_equals_masked_attention_with_empty_rows():
    gen = torch.Generator().manual_seed(1)
    B, h, n, m, d = 3, 2, 5, 6, 4
    q, k, v = (torch.randn(B, h, s, d, generator=gen) for s in (n, m, m))
    mask = torch.rand(B, n, m, generator=gen) < 0.5
    mask[0, 1] = False  # a receiver that observes nothing
    mask[2] = False  # a world where nobody observes anything
    dense = masked_attention(q, k, v, mask, "manual")  # [B, h, n, d]
    e = mask_to_edges(mask)
    recv, send = e.flat(n, m)
    flat = lambda x: x.transpose(1, 2).flatten(0, 1)  # [B, h, s, d] -> [B*s, h, d]
    for impl in ("gather", "csr"):
        sparse = edge_attention(flat(q), flat(k), flat(v), recv, send, impl=impl).unflatten(0, (B, n)).transpose(1, 2)
        torch.testing.assert_close(sparse, dense, atol=1e-6, rtol=0)
        assert (sparse[0, :, 1] == 0).all() and (sparse[2] == 0).all()


@pytest.mark.parametrize("relative", [False, True])
def test_edge_attention_csr_kernels_give_the_gather_kernels_outputs_and_gradients(relative):
    """The sparse-matrix kernels against the gathers: every output and every input's gradient, with receivers that
    hear nobody (first, middle, last rows), a repeated edge and senders that nobody hears; equal to 1e-10 in
    float64, and in fp32 each kernel within 1e-5 of a tensor's largest entry of the float64 values."""
    gen = torch.Generator().manual_seed(3)
    R, S, h, d, c, E = 30, 25, 4, 8, 5, 200
    recv = torch.randint(1, R - 2, (E,), generator=gen).sort().values
    recv = recv[(recv != 10)]
    send = torch.randint(0, S - 3, (recv.numel(),), generator=gen)
    recv, send = torch.cat([recv, recv[-1:]]), torch.cat([send, send[-1:]])  # the last edge twice
    inputs = [torch.randn(R, h, d, generator=gen), torch.randn(S, h, d, generator=gen),
              torch.randn(S, h, d, generator=gen)]
    if relative:
        inputs += [torch.randn(recv.numel(), c, generator=gen), torch.randn(c, h, d, generator=gen),
                   torch.randn(c, h, d, generator=gen)]
    weights = torch.randn(R, h, d, generator=gen)
    results = {}
    for dtype in (torch.float32, torch.float64):
        for impl in ("gather", "csr"):
            leaves = [x.to(dtype).clone().requires_grad_() for x in inputs]
            out = edge_attention(*leaves[:3], recv, send, *leaves[3:], impl=impl)
            assert out.dtype == dtype
            (out * weights.to(dtype)).sum().backward()
            results[impl, dtype] = [out.detach(), *(x.grad for x in leaves)]
    exact = results["gather", torch.float64]
    for csr, gather in zip(results["csr", torch.float64], exact):
        torch.testing.assert_close(csr, gather, atol=1e-10, rtol=0)
    for impl in ("gather", "csr"):
        for fp32, reference in zip(results[impl, torch.float32], exact):
            torch.testing.assert_close(fp32.double(), reference, atol=1e-5 * reference.abs().max().item(), rtol=0)
    assert (results["csr", torch.float32][0][[0, 10, R - 1]] == 0).all()


def test_edge_attention_csr_kernels_take_bf16_inputs():
    """Asked for explicitly with bf16 inputs, the sparse-matrix kernels compute in fp32 (they take no bf16) and
    return bf16, within bf16's rounding of the gathers' outputs."""
    gen = torch.Generator().manual_seed(5)
    recv, send = torch.tensor([0, 0, 1, 3, 3, 3]), torch.tensor([1, 2, 0, 0, 1, 2])
    q, k, v = (torch.randn(n, 2, 4, generator=gen).bfloat16() for n in (4, 3, 3))
    outs = {impl: edge_attention(q, k, v, recv, send, impl=impl) for impl in ("gather", "csr")}
    assert outs["csr"].dtype == torch.bfloat16
    torch.testing.assert_close(outs["csr"].float(), outs["gather"].float(), atol=2e-2, rtol=2e-2)


@pytest.mark.parametrize("impl", ["gather", "csr"])
@pytest.mark.parametrize("senders", [0, 3])
def test_edge_attention_without_edges_gives_zeros_and_zero_gradients(impl, senders):
    q = torch.randn(5, 2, 4, requires_grad=True)
    k, v = (torch.randn(senders, 2, 4, requires_grad=True) for _ in range(2))
    none = torch.zeros(0, dtype=torch.long)
    out = edge_attention(q, k, v, none, none, torch.zeros(0, 3), torch.randn(3, 2, 4), torch.randn(3, 2, 4), impl=impl)
    out.sum().backward()
    assert out.shape == (5, 2, 4) and (out == 0).all() and (q.grad == 0).all()


def test_edge_attention_impl_auto_picks_csr_for_fp32_on_the_cpu_and_rejects_unknown_impls():
    from torchrl_hgat.modules.hgat import resolve_edge_impl

    assert resolve_edge_impl("auto", torch.zeros(1)) == "csr"
    assert resolve_edge_impl("auto", torch.zeros(1, dtype=torch.bfloat16)) == "gather"
    assert resolve_edge_impl("gather", torch.zeros(1)) == "gather"
    with pytest.raises(ValueError, match="edge impl must be one of"):
        resolve_edge_impl("dense", torch.zeros(1))


def _world(B=3, N=7, n=11, side=40.0, seed=1, masks="dense"):
    env = UAVReconEnv(num_envs=B, n_uavs=N, n_pois=n, area_size=side, masks=masks, seed=seed)
    td = env.reset()
    td["uav", "action"] = torch.randint(0, 5, (B, N), generator=torch.Generator().manual_seed(seed))
    return env, env.step(td)["next"]


@pytest.mark.parametrize("cls", [HGATQNet, HGATActor])
@pytest.mark.parametrize("comm,obs_hgat", [(True, True), (False, True), (True, False)])
def test_dense_and_sparse_attention_give_the_same_outputs_and_gradients(cls, comm, obs_hgat):
    env, td = _world()
    td["uav", "obs_mask", "poi"][1] = False  # nobody sees a PoI in world 1
    for key in [("uav", "obs_mask", "uav"), ("uav", "comm_mask", "uav")]:
        td[key][0, 3] = False  # an isolated agent: hears and observes nobody, itself included
        td[key][0, :, 3] = False
    td["uav", "hidden"] = torch.randn(3, 7, 32, generator=torch.Generator().manual_seed(2))
    kw = dict(group="uav", hidden=32, heads=4, comm=comm, obs_hgat=obs_hgat, normalize_states=True)
    dense, sparse = cls.from_env(env, attention="dense", **kw), cls.from_env(env, attention="sparse", **kw)
    sparse.load_state_dict(dense.state_dict())
    out_d, out_s = dense(td.clone()), sparse(td.clone())
    key = (("uav", "action_value") if cls is HGATQNet else ("uav", "logits"))
    torch.testing.assert_close(out_s[key], out_d[key], atol=1e-5, rtol=0)
    torch.testing.assert_close(out_s["next", "uav", "hidden"], out_d["next", "uav", "hidden"], atol=1e-5, rtol=0)
    out_d[key].square().sum().backward()
    out_s[key].square().sum().backward()
    for (name, p_d), p_s in zip(dense.named_parameters(), sparse.parameters()):
        if p_d.grad is not None:
            torch.testing.assert_close(p_s.grad, p_d.grad, atol=1e-4, rtol=1e-4, msg=name)


def test_env_without_masks_follows_the_same_rules():
    """masks="none": no mask keys, and the same states, rewards and metrics as masks="dense" for the same seed."""
    (dense, td_d), (none, td_n) = _world(masks="dense"), _world(masks="none")
    assert ("uav", "obs_mask") not in td_n.keys(True) and ("uav", "comm_mask") not in none.observation_spec.keys(True)
    gen = torch.Generator().manual_seed(5)
    for _ in range(40):
        action = torch.randint(0, 5, (3, 7), generator=gen)
        td_d["uav", "action"], td_n["uav", "action"] = action, action.clone()
        out_d, out_n = dense.step(td_d)["next"], none.step(td_n)["next"]
        assert torch.equal(out_n["uav", "state"], out_d["uav", "state"])
        assert torch.equal(out_n["uav", "reward"], out_d["uav", "reward"])
        for m in ("coverage", "fairness", "energy"):
            assert torch.equal(out_n["metrics", m], out_d["metrics", m])
        td_d, td_n = out_d, out_n


def test_masks_rebuilt_from_stored_states_equal_the_emitted_ones():
    env = UAVReconEnv(num_envs=4, n_uavs=9, n_pois=30, area_size=60.0, masks="dense", seed=3)
    rollout = env.rollout(30, break_when_any_done=False)  # [4, 30]
    rule = env.neighbour_rule()
    for td in (rollout, rollout["next"]):
        flat = {k: td.get(k).flatten(0, 1) for k in rule.in_keys}
        edges = rule(flat)
        for key in rule.mask_keys:
            stored = td.get(key).flatten(0, 1)
            assert torch.equal(edges_to_mask(edges[key], *stored.shape), stored), key


def test_auto_masks_and_attention_pick_by_size():
    assert UAVReconEnv(n_uavs=20, n_pois=120).masks == "dense"
    big = UAVReconEnv(n_uavs=600, n_pois=3600)
    assert big.masks == "none"
    assert HGATQNet.from_env(big, group="uav", hidden=8, heads=2).sparse
    assert not HGATQNet.from_env(UAVReconEnv(), group="uav", hidden=8, heads=2).sparse
    with pytest.raises(ValueError, match="masks must be one of"):
        UAVReconEnv(masks="sparse")
    with pytest.raises(ValueError, match="attention must be one of"):
        HGATQNet.from_env(UAVReconEnv(), group="uav", attention="cell")


def test_a_policy_acts_on_a_world_without_masks_as_on_one_with_them():
    (dense, td_d), (none, td_n) = _world(masks="dense"), _world(masks="none")
    net_d = HGATQNet.from_env(dense, group="uav", hidden=32, heads=4)
    net_n = HGATQNet.from_env(none, group="uav", hidden=32, heads=4)  # rebuilds the neighbour lists
    net_n.load_state_dict(net_d.state_dict())
    torch.testing.assert_close(net_n(td_n)["uav", "action_value"], net_d(td_d)["uav", "action_value"],
                               atol=1e-5, rtol=0)


@pytest.mark.slow
def test_ten_thousand_uavs_step_and_act_within_a_memory_cap():
    """10,000 UAVs and 60,000 PoIs at the paper's density in one world: 2 steps of an HGAT policy in < 1.5 GB."""
    code = textwrap.dedent("""
        import resource, torch
        from torchrl_hgat.envs import UAVReconEnv
        from torchrl_hgat.modules import HGATQNet
        torch.set_num_threads(1)
        N = 10_000
        env = UAVReconEnv(num_envs=1, n_uavs=N, n_pois=6 * N, area_size=200.0 * (N / 20) ** 0.5, seed=0)
        net = HGATQNet.from_env(env, group="uav", hidden=64, heads=4)
        td = env.reset()
        with torch.no_grad():
            for _ in range(2):
                td["uav", "action"] = net(td)["uav", "action_value"].argmax(-1)
                td = env.step(td)["next"]
        assert env.masks == "none" and td["uav", "state"].shape == (1, N, 4)
        assert bool(td["metrics", "coverage"].gt(0).all())
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=900)  # a hang guard, generous for a loaded machine
    assert out.returncode == 0, out.stderr
    peak_mb = int(out.stdout.split()[-1]) / 1024
    assert peak_mb < 1500, peak_mb


@pytest.mark.parametrize("algo", ["hgat_vb", "hgat_ac"])
def test_training_on_a_world_without_masks_gives_the_losses_of_stored_masks(algo):
    """The replay of a masks="none" world holds states only; the losses on its rebuilt neighbour lists equal the
    losses on the stored masks of the same transitions (masks="dense")."""
    from torchrl_hgat.algorithms import get_algorithm
    from torchrl_hgat.config import parse_overrides

    losses, stored = {}, {}
    for masks in ("dense", "none"):
        cfg = parse_overrides([f"algo={algo}", f"env.masks={masks}", "env.n_uavs=5", "env.n_pois=12",
                               "env.area_size=50", "env.num_envs=4", "model.hidden=16", "model.dtype=fp32"])
        algorithm = get_algorithm(cfg)
        torch.manual_seed(0)
        nets = algorithm.build_networks(cfg.env.make(num_envs=1))
        env = algorithm.make_env(nets, seed=0)
        torch.manual_seed(1)
        with torch.no_grad():
            data = env.rollout(4, algorithm.collection_policy(nets, 0.5), break_when_any_done=False).reshape(-1)
        stored[masks] = set(data.keys(True, True))
        out = algorithm.make_loss("uav", nets["uav"])(data)
        losses[masks] = {k: v.detach() for k, v in out.items() if k.startswith("loss_")}
    assert ("uav", "obs_mask", "poi") in stored["dense"]
    assert not any("mask" in "".join(k if isinstance(k, tuple) else (k,)) for k in stored["none"])
    assert losses["none"].keys() == losses["dense"].keys()
    for k in losses["dense"]:
        torch.testing.assert_close(losses["none"][k], losses["dense"][k], atol=1e-5, rtol=1e-5, msg=k)


def test_radius_edges_in_a_wide_world_with_a_small_radius():
    """Far more cells than entities (the binary-search branch): still exactly the dense mask."""
    gen = torch.Generator().manual_seed(7)
    a = torch.rand(2, 40, 2, generator=gen) * 1000.0
    b = torch.cat([a + torch.rand(2, 40, 2, generator=gen) * 2.0, torch.rand(2, 25, 2, generator=gen) * 1000.0], 1)
    edges = radius_edges(a, b, 2.0)
    assert len(edges) >= 40
    assert torch.equal(edges_to_mask(edges, 2, 40, 65), squared_distance(a, b) < 4.0)
