"""Tests of the HGAT modules: loop references, invariances, masks, scaling, recurrence, exploration."""
from __future__ import annotations

import copy
import math

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import Transform, TransformedEnv
from torchrl.envs.utils import ExplorationType, set_exploration_type

from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv
from torchrl_hgat.modules import (
    GRUCell,
    HGATActor,
    HGATCore,
    HGATCritic,
    HGATLayer,
    HGATQNet,
    egreedy_policy,
    eps_categorical_policy,
    make_recurrent_transform,
    masked_attention,
    set_epsilon,
)
from torchrl_hgat.modules.hgat import observed_only, resolve_impl
from torchrl_hgat.plots import plot_attention

H = 16  # small hidden size keeps the file fast; the maths does not depend on it
STATE_DIMS = {"uav": 4, "poi": 2}
OBS_GROUPS = ["uav", "poi"]


def uav_td(B=2, N=5, n=7, area=40.0, obs=15.0, comm=30.0, seed=0, hidden=None, offset=0.0):
    """A UAV-recon TensorDict laid out as the env emits it, masks from distances (self-loops True)."""
    g = torch.Generator().manual_seed(seed)
    pos = torch.rand(B, N, 2, generator=g) * area + offset
    uav = torch.cat([pos, (torch.rand(B, N, 2, generator=g) - 0.5) * 10], -1)
    poi = torch.rand(B, n, 2, generator=g) * area
    return uav_td_from(uav, poi, obs, comm, hidden)


def uav_td_from(uav, poi, obs=15.0, comm=30.0, hidden=None):
    B, N, n = uav.shape[0], uav.shape[1], poi.shape[1]
    d_uu = torch.cdist(uav[..., :2], uav[..., :2])
    d_up = torch.cdist(uav[..., :2], poi)
    group = {
        "state": uav,
        "obs_mask": TensorDict({"uav": d_uu < obs, "poi": d_up < obs}, [B, N]),
        "comm_mask": TensorDict({"uav": d_uu < comm}, [B, N]),
    }
    if hidden is not None:
        group["hidden"] = hidden
    return TensorDict({"uav": TensorDict(group, [B, N]), "poi": TensorDict({"state": poi}, [B, n])}, [B])


def qnet(**config):
    torch.manual_seed(0)
    return HGATQNet("uav", STATE_DIMS, OBS_GROUPS, hidden=config.pop("hidden", H), **config)


def q_values(net, td):
    return net(td.clone())["uav", "action_value"]


# ---------------------------------------------------------------------------------- loop references
def ref_layer(layer: HGATLayer, query, senders, masks):
    """HGAT layer written as a plain loop over worlds, agents, groups, heads and observed entities."""
    B, n_a, _ = query.shape
    hid, heads = layer.hidden, layer.heads
    d = hid // heads
    out = torch.zeros(B, n_a, hid, dtype=query.dtype)
    for b in range(B):
        for i in range(n_a):
            parts = []
            for gi, g in enumerate(layer.groups):
                w_q = layer.query.weight[gi * hid:(gi + 1) * hid]
                w_k, w_v = layer.key_value[g].weight[:hid], layer.key_value[g].weight[hid:]
                q = w_q @ query[b, i]
                agg = torch.zeros(hid, dtype=query.dtype)
                observed = [j for j in range(senders[g].shape[1]) if masks[g][b, i, j]]
                for head in range(heads):
                    sl = slice(head * d, (head + 1) * d)
                    if not observed:
                        continue
                    scores = torch.stack([q[sl] @ (w_k[sl] @ senders[g][b, j]) / math.sqrt(d) for j in observed])
                    alpha = torch.softmax(scores, 0)
                    agg[sl] = sum(alpha[t] * (w_v[sl] @ senders[g][b, j]) for t, j in enumerate(observed))
                parts.append(agg)
            out[b, i] = layer.f_g(torch.cat(parts))
    return out


def ref_core(core: HGATCore, states, obs_masks, comm_mask, h):
    """Whole network: per-entity encoders, loop-reference HGAT layers, torch.nn.GRUCell, FC."""
    a = core.group
    emb = {g: torch.stack([enc(s) for s in states[g].unbind(1)], 1) for g, enc in core.encoders.encoders.items()}
    e1 = ref_layer(core.obs.layer, emb[a], emb, obs_masks)
    x = e1
    for layer in core.comm.hops:
        x = ref_layer(layer, x, {a: x}, {a: comm_mask})
    cell = torch.nn.GRUCell(2 * core.hidden, core.hidden).to(h.dtype)
    mine = core.recurrent.cell
    cell.load_state_dict({"weight_ih": mine.ih.weight, "bias_ih": mine.ih.bias,
                          "weight_hh": mine.hh.weight, "bias_hh": mine.hh.bias})
    inp = torch.cat([e1, x], -1)
    h_next = torch.stack([cell(inp[:, i], h[:, i]) for i in range(inp.shape[1])], 1)
    return core.recurrent.head(h_next), h_next


def random_masks(B, n_a, n_l, seed):
    g = torch.Generator().manual_seed(seed)
    m = torch.rand(B, n_a, n_l, generator=g) < 0.4
    m[0, 0] = False  # an all-False row
    return m


@pytest.mark.parametrize("impl", ["manual", "sdpa", "auto"])
def test_layer_equals_loop_reference(impl):
    torch.manual_seed(1)
    layer = HGATLayer(6, {"uav": 5, "poi": 3}, hidden=H, heads=4, attn_impl=impl).double()
    query = torch.randn(3, 4, 6, dtype=torch.float64)
    senders = {"uav": torch.randn(3, 4, 5, dtype=torch.float64), "poi": torch.randn(3, 9, 3, dtype=torch.float64)}
    masks = {"uav": random_masks(3, 4, 4, 0), "poi": random_masks(3, 4, 9, 1)}
    masks["poi"][1, 2] = False
    out = layer(query, senders, masks)
    torch.testing.assert_close(out, ref_layer(layer, query, senders, masks), atol=1e-5, rtol=0)
    out_w, weights = layer(query, senders, masks, return_weights=True)
    torch.testing.assert_close(out_w, out, atol=1e-5, rtol=0)
    for g, w in weights.items():
        assert w.shape == (3, 4, 4, masks[g].shape[-1])
        assert (w[~masks[g].unsqueeze(1).expand_as(w)] == 0).all()
        row_any = masks[g].any(-1).unsqueeze(1).expand(3, 4, 4)
        torch.testing.assert_close(w.sum(-1), row_any.double())


def test_network_equals_loop_reference():
    core = HGATCore("uav", STATE_DIMS, OBS_GROUPS, hidden=H, heads=4, n_hops=2).double()
    td = uav_td(B=2, N=4, n=6).apply(lambda x: x.double() if x.is_floating_point() else x)
    states = {g: td[g, "state"] for g in ("uav", "poi")}
    obs_masks = {g: td["uav", "obs_mask", g] for g in ("uav", "poi")}
    obs_masks["poi"][0, 1] = False
    obs_masks["poi"][0, :, 2] = False  # PoIs nobody observes: the fast path drops them, padded per world
    obs_masks["poi"][1, :, :4] = False
    comm = td["uav", "comm_mask", "uav"]
    h = torch.randn(2, 4, H, dtype=torch.float64)
    out, h_next = core(states, obs_masks, comm, h)
    ref_out, ref_h = ref_core(core, states, obs_masks, comm, h)
    torch.testing.assert_close(out, ref_out, atol=1e-5, rtol=0)
    torch.testing.assert_close(h_next, ref_h, atol=1e-5, rtol=0)
    unpruned, _, _ = core(states, obs_masks, comm, h, return_attention=True)
    torch.testing.assert_close(unpruned, out, atol=1e-10, rtol=0)


def test_observed_only_keeps_exactly_the_observed_entities():
    states = torch.arange(2 * 5 * 2, dtype=torch.float32).view(2, 5, 2)
    mask = torch.zeros(2, 3, 5, dtype=torch.bool)
    mask[0, 0, 3] = mask[0, 2, 1] = mask[1, 1, 4] = True
    kept, kept_mask = observed_only(states, mask)
    assert kept.shape == (2, 2, 2) and kept_mask.shape == (2, 3, 2)
    assert torch.equal(kept[0], states[0, [1, 3]]) and torch.equal(kept[1, 0], states[1, 4])
    assert torch.equal(kept_mask[0], mask[0][:, [1, 3]]) and kept_mask[1].sum() == 1
    full = torch.ones(2, 3, 5, dtype=torch.bool)
    assert observed_only(states, full)[0] is states
    assert observed_only(states, torch.zeros(2, 3, 5, dtype=torch.bool))[0].shape == (2, 1, 2)


def test_observed_only_rounds_the_count_up_with_unobserved_entities():
    states = torch.arange(2 * 7 * 2, dtype=torch.float32).view(2, 7, 2)
    mask = torch.zeros(2, 3, 7, dtype=torch.bool)
    mask[0, 0, 3] = mask[0, 2, 1] = mask[1, 1, 4] = True  # k = 2
    kept, kept_mask = observed_only(states, mask, multiple=4)
    assert kept.shape == (2, 4, 2) and kept_mask.shape == (2, 3, 4)
    assert torch.equal(kept[0, :2], states[0, [1, 3]]) and torch.equal(kept[1, 0], states[1, 4])
    assert kept_mask.sum() == 3 and not kept_mask[:, :, 2:].any()  # the padding is unobserved
    assert observed_only(states, mask, multiple=5)[0].shape == (2, 5, 2)
    assert observed_only(states, mask, multiple=8)[0] is states  # rounded past n_l: every entity, unchanged


def test_gru_cell_matches_torch():
    torch.manual_seed(0)
    mine, ref = GRUCell(6, 8), torch.nn.GRUCell(6, 8)
    ref.load_state_dict({"weight_ih": mine.ih.weight, "bias_ih": mine.ih.bias,
                         "weight_hh": mine.hh.weight, "bias_hh": mine.hh.bias})
    x, h = torch.randn(5, 6), torch.randn(5, 8)
    torch.testing.assert_close(mine(x, h), ref(x, h), atol=1e-6, rtol=0)


def test_sdpa_equals_manual_attention_with_empty_rows():
    q, k, v = torch.randn(2, 4, 5, 8), torch.randn(2, 4, 7, 8), torch.randn(2, 4, 7, 8)
    mask = random_masks(2, 5, 7, 3)
    mask[1] = False
    manual, sdpa = masked_attention(q, k, v, mask, "manual"), masked_attention(q, k, v, mask, "sdpa")
    torch.testing.assert_close(sdpa, manual, atol=1e-5, rtol=0)
    torch.testing.assert_close(masked_attention(q, k, v, mask), manual, atol=1e-5, rtol=0)
    assert (sdpa[1] == 0).all() and (sdpa[0, :, 0] == 0).all()


def test_auto_attention_picks_the_hand_written_one_only_for_bf16_training_on_cpu():
    q = torch.randn(1, 1, 2, 4)
    assert resolve_impl("auto", q) == "sdpa"
    assert resolve_impl("auto", q.bfloat16()) == "sdpa"
    assert resolve_impl("auto", q.bfloat16().requires_grad_()) == "manual"
    assert resolve_impl("sdpa", q.bfloat16().requires_grad_()) == "sdpa"


# ---------------------------------------------------------------------------- behavioural properties
def test_unobserved_entity_changes_nothing():
    net = qnet()
    td = uav_td(B=1, N=4, n=5, area=30.0, seed=2)
    td["uav", "obs_mask", "poi"][..., 3] = False  # nobody observes PoI 3
    before = q_values(net, td)
    td["poi", "state"][0, 3] += torch.tensor([50.0, -20.0])
    torch.testing.assert_close(q_values(net, td), before, atol=0, rtol=0)


def chain_td():
    """4 UAVs: UAV k observes only PoI k; UAV 0 hears 1, UAV 1 hears 2 (plus self-loops)."""
    uav = torch.tensor([[[10.0, 10, 1, 0], [20, 10, 0, 1], [30, 10, -1, 0], [40, 10, 0, -1]]])
    td = uav_td_from(uav, torch.rand(1, 4, 2) * 40)
    eye = torch.eye(4, dtype=torch.bool).unsqueeze(0)
    td["uav", "obs_mask", "uav"] = eye.clone()
    td["uav", "obs_mask", "poi"] = eye.clone()
    comm = eye.clone()
    comm[0, 0, 1] = comm[0, 1, 2] = True
    td["uav", "comm_mask", "uav"] = comm
    return td


@pytest.mark.parametrize("n_hops", [1, 2])
def test_unobserved_entity_reaches_agent_only_through_communication(n_hops):
    net = qnet(n_hops=n_hops)
    td = chain_td()
    before = q_values(net, td)
    moved = td.clone()
    moved["poi", "state"][0, 1] += 7.0  # observed by UAV 1 only, which UAV 0 hears
    moved["poi", "state"][0, 2] += 7.0  # observed by UAV 2 only, two hops from UAV 0
    after = q_values(net, moved)
    assert not torch.allclose(after[0, 1], before[0, 1])  # the observer
    assert not torch.allclose(after[0, 0], before[0, 0])  # hears UAV 1
    torch.testing.assert_close(after[0, 3], before[0, 3], atol=0, rtol=0)  # hears nobody
    only_two_hops = td.clone()
    only_two_hops["poi", "state"][0, 2] += 7.0
    q2 = q_values(net, only_two_hops)
    if n_hops == 1:
        torch.testing.assert_close(q2[0, 0], before[0, 0], atol=0, rtol=0)
    else:
        assert not torch.allclose(q2[0, 0], before[0, 0])
    no_comm = td.clone()
    no_comm["uav", "comm_mask", "uav"] = torch.eye(4, dtype=torch.bool).unsqueeze(0)
    base = q_values(net, no_comm)
    no_comm["poi", "state"][0, 1] += 7.0
    torch.testing.assert_close(q_values(net, no_comm)[0, 0], base[0, 0], atol=0, rtol=0)


def test_permuting_agents_permutes_outputs_and_permuting_pois_changes_nothing():
    net = qnet(n_hops=2)
    td = uav_td(B=2, N=6, n=9, area=30.0, seed=3, hidden=torch.randn(2, 6, H))
    out = net(td.clone())
    q, h = out["uav", "action_value"], out["next", "uav", "hidden"]
    p = torch.randperm(6)
    perm = td.clone()
    perm["uav", "state"] = td["uav", "state"][:, p]
    perm["uav", "hidden"] = td["uav", "hidden"][:, p]
    perm["uav", "obs_mask", "uav"] = td["uav", "obs_mask", "uav"][:, p][:, :, p]
    perm["uav", "obs_mask", "poi"] = td["uav", "obs_mask", "poi"][:, p]
    perm["uav", "comm_mask", "uav"] = td["uav", "comm_mask", "uav"][:, p][:, :, p]
    out_p = net(perm)
    torch.testing.assert_close(out_p["uav", "action_value"], q[:, p], atol=1e-5, rtol=0)
    torch.testing.assert_close(out_p["next", "uav", "hidden"], h[:, p], atol=1e-5, rtol=0)
    k = torch.randperm(9)
    perm_poi = td.clone()
    perm_poi["poi", "state"] = td["poi", "state"][:, k]
    perm_poi["uav", "obs_mask", "poi"] = td["uav", "obs_mask", "poi"][:, :, k]
    torch.testing.assert_close(q_values(net, perm_poi), q, atol=1e-5, rtol=0)


@pytest.mark.parametrize("dtype", ["fp32", "bf16"])
@pytest.mark.parametrize("impl", ["manual", "sdpa", "auto"])
def test_all_false_rows_give_finite_outputs_and_gradients(dtype, impl):
    net = qnet(dtype=dtype, attn_impl=impl)
    td = uav_td(B=2, N=5, n=7, seed=4, hidden=torch.randn(2, 5, H))
    for key in [("uav", "obs_mask", "uav"), ("uav", "obs_mask", "poi"), ("uav", "comm_mask", "uav")]:
        td[key][0, 2] = False  # a dead agent: no row ...
        td[key][0, :, 2 if key[-1] == "uav" else 0] = False  # ... and nobody sees it (or PoI 0)
    td["uav", "obs_mask", "poi"][1] = False  # nobody sees any PoI in world 1
    out = net(td)
    q = out["uav", "action_value"]
    assert q.isfinite().all() and out["next", "uav", "hidden"].isfinite().all()
    q.sum().backward()
    assert all(p.grad.isfinite().all() for p in net.parameters())
    attention = net.attention(td)
    assert (attention["obs"]["poi"][1] == 0).all()
    assert (attention["obs"]["uav"][0, :, 2] == 0).all() and (attention["comm"][0][0, :, 2] == 0).all()


def test_dead_prey_in_predator_prey_env_gives_finite_outputs():
    env = PredatorPreyEnv(num_envs=2, seed=0)
    alive = torch.ones(2, 5, dtype=torch.bool)
    alive[0, 1] = False
    alive[1] = False
    td = env.reset(TensorDict({"prey": TensorDict({"alive": alive}, [2, 5])}, [2]), set_state=True)
    assert not td["prey", "obs_mask", "prey"][0, 1].any()
    pred, prey = (HGATQNet.from_env(env, group=g, hidden=H) for g in ("predator", "prey"))
    out = prey(pred(td.clone()))
    for g in ("predator", "prey"):
        assert out[g, "action_value"].isfinite().all() and out["next", g, "hidden"].isfinite().all()
    moved = td.clone()
    moved["prey", "state"][0, 1, :2] = torch.tensor([50.0, 50.0])
    torch.testing.assert_close(q_values_group(pred, moved, "predator")[0], q_values_group(pred, td, "predator")[0],
                               atol=0, rtol=0)


def q_values_group(net, td, group):
    return net(td.clone())[group, "action_value"]


@pytest.fixture(scope="module")
def shared_net():
    return qnet()


@pytest.mark.parametrize("n_uavs", [1, 7, 20, 40, 1000])
def test_same_parameters_run_on_any_number_of_uavs(shared_net, n_uavs):
    net = shared_net
    B = 1 if n_uavs == 1000 else 2
    td = uav_td(B=B, N=n_uavs, n=120, area=200.0, seed=n_uavs)
    out = net(td)
    assert out["uav", "action_value"].shape == (B, n_uavs, 5)
    assert out["next", "uav", "hidden"].shape == (B, n_uavs, H)
    assert out["uav", "action_value"].isfinite().all()


def test_keys_and_values_are_computed_once_per_observed_entity():
    net = qnet()
    td = uav_td(B=3, N=6, n=40, area=60.0, seed=11)
    rows = {}
    for g in ("uav", "poi"):
        net.core.obs.layer.key_value[g].register_forward_hook(
            lambda mod, args, out, g=g: rows.__setitem__(g, tuple(args[0].shape)))
    net(td)
    seen = int(td["uav", "obs_mask", "poi"].any(-2).sum(-1).max())
    assert rows["uav"] == (3, 6, H)  # one key/value per UAV and world, not per (agent, UAV) pair
    assert rows["poi"] == (3, seen, H) and seen < 40  # only PoIs somebody observes


def test_far_away_agents_do_not_change_the_others():
    """7 UAVs alone vs the same 7 UAVs with 33 more far away (no edges): the 7 outputs are equal."""
    net = qnet()
    small = uav_td(B=2, N=7, n=10, seed=5)
    far = uav_td(B=2, N=33, n=10, seed=6, offset=1000.0)
    big = uav_td_from(torch.cat([small["uav", "state"], far["uav", "state"]], 1), small["poi", "state"])
    torch.testing.assert_close(q_values(net, big)[:, :7], q_values(net, small), atol=1e-5, rtol=0)


def test_leading_batch_dims_and_empty_batch():
    net = qnet()
    td = uav_td(B=6, N=4, n=5, hidden=torch.randn(6, 4, H))
    flat = net(td.clone())
    nested = net(td.clone().reshape(2, 3))
    torch.testing.assert_close(nested["uav", "action_value"].reshape(6, 4, 5), flat["uav", "action_value"])
    single = net(td[1].clone())
    torch.testing.assert_close(single["uav", "action_value"], flat["uav", "action_value"][1], atol=1e-6, rtol=0)


# -------------------------------------------------------------------------------------- recurrence
def test_hidden_state_zero_when_absent_and_at_is_init():
    net = qnet()
    hidden = torch.randn(2, 5, H)
    plain = uav_td(B=2, N=5, n=7)
    zeros = uav_td(B=2, N=5, n=7, hidden=torch.zeros(2, 5, H))
    torch.testing.assert_close(q_values(net, plain), q_values(net, zeros), atol=0, rtol=0)
    given = uav_td(B=2, N=5, n=7, hidden=hidden)
    with_state = q_values(net, given)
    given["is_init"] = torch.tensor([[True], [False]])
    mixed = q_values(net, given)
    torch.testing.assert_close(mixed[0], q_values(net, zeros)[0], atol=0, rtol=0)
    torch.testing.assert_close(mixed[1], with_state[1], atol=0, rtol=0)
    assert not torch.allclose(with_state[0], mixed[0])


def test_actor_and_critic_keep_separate_hidden_states():
    env = UAVReconEnv(num_envs=2, n_uavs=3, n_pois=6, seed=0)
    actor = HGATActor.from_env(env, group="uav", hidden=H, hidden_key="actor_hidden")
    critic = HGATCritic.from_env(env, group="uav", hidden=8, hidden_key="critic_hidden")
    td = critic(actor(env.reset()))
    assert td["uav", "logits"].shape == td["uav", "action_value"].shape == (2, 3, 5)
    assert td["next", "uav", "actor_hidden"].shape == (2, 3, H)
    assert td["next", "uav", "critic_hidden"].shape == (2, 3, 8)
    assert ("next", "uav", "hidden") not in td.keys(True)
    tenv = TransformedEnv(env, make_recurrent_transform(env, actor, critic))
    for key, size in [("actor_hidden", H), ("critic_hidden", 8)]:
        assert tenv.full_observation_spec["uav", key].shape == (2, 3, size)


class StaggeredTruncation(Transform):
    """Test helper: world b is truncated every ``limits[b]`` steps, so worlds reset at different times."""

    def __init__(self, limits):
        super().__init__()
        self.limits = torch.as_tensor(limits)
        self.t = torch.zeros_like(self.limits)

    def _step(self, tensordict, next_tensordict):
        self.t += 1
        cut = (self.t >= self.limits).unsqueeze(-1)
        for key in ("truncated", "done"):
            next_tensordict.set(key, next_tensordict.get(key) | cut)
        return next_tensordict

    def _reset(self, tensordict, tensordict_reset):
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        self.t[slice(None) if reset is None else reset.reshape(-1)] = 0
        return tensordict_reset


def test_hidden_state_resets_at_episode_starts_in_collector_with_partial_resets():
    B, T = 4, 12
    base = UAVReconEnv(num_envs=B, n_uavs=3, n_pois=6, episode_length=50, seed=0)
    net = HGATQNet.from_env(base, group="uav", hidden=H)
    env = TransformedEnv(base, StaggeredTruncation([2, 3, 4, 5]))
    env.append_transform(make_recurrent_transform(env, net))
    collector = Collector(env, egreedy_policy(net), frames_per_batch=B * T, total_frames=B * T)
    batch = next(iter(collector))
    collector.shutdown()
    assert batch.batch_size == (B, T)
    is_init = batch["is_init"].squeeze(-1)
    done = batch["next", "done"].squeeze(-1)
    assert is_init[:, 0].all()
    assert torch.equal(is_init[:, 1:], done[:, :-1])
    assert is_init[:, 1:].any() and not torch.equal(is_init[0], is_init[1])  # partial resets happened
    h, h_next = batch["uav", "hidden"], batch["next", "uav", "hidden"]
    assert (h[is_init] == 0).all()
    carried = ~is_init[:, 1:]
    torch.testing.assert_close(h[:, 1:][carried], h_next[:, :-1][carried], atol=0, rtol=0)
    assert (h_next.abs().sum(-1) > 0).all()
    # replaying the batch step by step from zero states gives the Q-values the collector stored
    state = torch.zeros(B, 3, H)
    for t in range(T):
        step = batch[:, t].clone()
        state = torch.where(step["is_init"].unsqueeze(-1), torch.zeros_like(state), state)
        step["uav", "hidden"] = state
        with torch.no_grad():
            net(step)
        torch.testing.assert_close(step["uav", "action_value"], batch["uav", "action_value"][:, t], atol=1e-5, rtol=0)
        state = step["next", "uav", "hidden"]


# ------------------------------------------------------------------------------- env construction
def test_from_env_uav_recon():
    env = UAVReconEnv(num_envs=2, n_uavs=4, n_pois=6, seed=0)
    net = HGATQNet.from_env(env, group="uav", hidden=H)
    assert net.core.encoders.encoders["uav"][0].in_features == 4
    assert net.core.encoders.encoders["poi"][0].in_features == 2
    assert net.core.obs.layer.groups == ["uav", "poi"]
    assert net.n_actions == 5
    td = net(env.reset())
    assert td["uav", "action_value"].shape == (2, 4, 5)
    with pytest.raises(ValueError):
        HGATQNet.from_env(env, group="poi")


def test_from_env_predator_prey_groups_have_separate_parameters():
    env = PredatorPreyEnv(num_envs=2, n_predators=3, n_prey=4, seed=0)
    pred = HGATActor.from_env(env, group="predator", hidden=H)
    prey = HGATActor.from_env(env, group="prey", hidden=H)
    assert set(pred.core.obs.layer.groups) == set(prey.core.obs.layer.groups) == {"predator", "prey"}
    ptrs = {p.data_ptr() for p in pred.parameters()}
    assert ptrs.isdisjoint(p.data_ptr() for p in prey.parameters())
    td = prey(pred(env.reset()))
    assert td["predator", "logits"].shape == (2, 3, 5) and td["prey", "logits"].shape == (2, 4, 5)
    # one set of parameters serves every agent of the group: swapping two predators swaps their outputs
    swapped = env.reset()
    swapped.update(td.select(("predator", "state"), ("prey", "state")))
    swapped["predator", "obs_mask", "prey"] = td["predator", "obs_mask", "prey"]
    swapped["predator", "comm_mask", "predator"] = td["predator", "comm_mask", "predator"]
    p = torch.tensor([1, 0, 2])
    for key in [("predator", "state"), ("predator", "obs_mask", "prey")]:
        swapped[key] = td[key][:, p]
    swapped["predator", "comm_mask", "predator"] = td["predator", "comm_mask", "predator"][:, p][:, :, p]
    torch.testing.assert_close(pred(swapped)["predator", "logits"], td["predator", "logits"][:, p], atol=1e-5, rtol=0)


def test_default_config_is_the_papers():
    net = HGATQNet("uav", STATE_DIMS, OBS_GROUPS)
    assert net.hidden == 256 and net.core.obs.layer.heads == 4 and len(net.core.comm.hops) == 1
    assert net.gru and net.hidden_key == "hidden" and net.dtype == "fp32"
    assert net.core.recurrent.cell.hh.in_features == 256 and net.core.recurrent.cell.ih.in_features == 512


# ---------------------------------------------------------------------------- training and ablations
CONFIGS = [{}, {"obs_hgat": False}, {"comm": False}, {"gru": False}, {"n_hops": 2}, {"dtype": "bf16"}]


@pytest.mark.parametrize("config", CONFIGS, ids=lambda c: ",".join(f"{k}={v}" for k, v in c.items()) or "full")
def test_q_learning_loss_reaches_every_parameter(config):
    net = qnet(**config)
    target = copy.deepcopy(net).requires_grad_(False)
    td = uav_td(B=4, N=6, n=10, area=30.0, seed=7, hidden=torch.randn(4, 6, H))
    nxt = uav_td(B=4, N=6, n=10, area=30.0, seed=8)
    td["next"] = nxt
    td["uav", "action"] = torch.randint(0, 5, (4, 6))
    td["next", "uav", "reward"] = torch.randn(4, 6, 1)
    net(td)
    nxt_in = td["next"].clone()
    if net.gru:
        nxt_in["uav", "hidden"] = td["next", "uav", "hidden"].detach()
    y = td["next", "uav", "reward"] + 0.95 * target(nxt_in)["uav", "action_value"].max(-1, keepdim=True).values
    q = td["uav", "action_value"].gather(-1, td["uav", "action"].unsqueeze(-1))
    torch.nn.functional.mse_loss(q, y).backward()
    for name, p in net.named_parameters():
        assert p.dtype == torch.float32, name
        assert p.grad is not None and p.grad.isfinite().all() and p.grad.abs().sum() > 0, name


def test_ablations_remove_what_they_name():
    full = qnet()
    td = uav_td(B=2, N=5, n=7, area=30.0, seed=9, hidden=torch.randn(2, 5, H))
    n_params = sum(p.numel() for p in full.parameters())

    no_obs = qnet(obs_hgat=False)
    assert no_obs.core.obs is None and list(no_obs.core.encoders.encoders) == ["uav"]
    assert not any("obs_mask" in k or k == ("poi", "state") for k in no_obs.in_keys)
    changed = td.clone()
    changed["poi", "state"] += 3.0
    changed["uav", "obs_mask", "poi"] = ~changed["uav", "obs_mask", "poi"]
    torch.testing.assert_close(q_values(no_obs, changed), q_values(no_obs, td), atol=0, rtol=0)

    no_comm = qnet(comm=False)
    assert no_comm.core.comm is None and ("uav", "comm_mask", "uav") not in no_comm.in_keys
    changed = td.clone()
    changed["uav", "comm_mask", "uav"] = torch.eye(5, dtype=torch.bool).expand(2, 5, 5).clone()
    torch.testing.assert_close(q_values(no_comm, changed), q_values(no_comm, td), atol=0, rtol=0)
    assert not torch.allclose(q_values(full, changed), q_values(full, td))

    no_gru = qnet(gru=False)
    assert not any(isinstance(m, GRUCell) for m in no_gru.modules())
    assert ("uav", "hidden") not in no_gru.in_keys and no_gru.out_keys == [("uav", "action_value")]
    out = no_gru(td.clone())
    assert ("next", "uav", "hidden") not in out.keys(True)
    changed = td.clone()
    changed["uav", "hidden"] = torch.randn(2, 5, H)
    torch.testing.assert_close(q_values(no_gru, changed), out["uav", "action_value"], atol=0, rtol=0)

    for ablated in (no_obs, no_comm, no_gru):
        assert sum(p.numel() for p in ablated.parameters()) < n_params


def test_bf16_autocast_keeps_fp32_weights_and_close_q_values():
    fp32, bf16 = qnet(), qnet(dtype="bf16")
    bf16.load_state_dict(fp32.state_dict())
    td = uav_td(B=4, N=6, n=10, hidden=torch.randn(4, 6, H))
    q32, q16 = q_values(fp32, td), q_values(bf16, td)
    assert q16.dtype == torch.float32 and all(p.dtype == torch.float32 for p in bf16.parameters())
    assert (q16 - q32).abs().max() < 0.05 * q32.abs().max() + 1e-2
    assert not torch.equal(q16, q32)


# ------------------------------------------------------------------------------------- exploration
def logits_td(logits, n_agents=1):
    B = logits.shape[0]
    return TensorDict({"uav": TensorDict({"logits": logits.clone()}, [B, n_agents])}, [B])


def test_egreedy_policy_greedy_uniform_and_per_agent():
    net = qnet()
    td = uav_td(B=400, N=5, n=7, area=30.0)
    greedy = egreedy_policy(net, eps_init=0.0)(td.clone())
    assert torch.equal(greedy["uav", "action"], greedy["uav", "action_value"].argmax(-1))
    policy = egreedy_policy(net, eps_init=1.0)
    explored = policy(td.clone())["uav", "action"]
    counts = torch.bincount(explored.flatten(), minlength=5).float() / explored.numel()
    assert (counts - 0.2).abs().max() < 0.03
    assert (explored != explored[:, :1]).any()  # agents of one world explore independently
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert torch.equal(policy(td.clone())["uav", "action"], greedy["uav", "action"])
    half = egreedy_policy(net, eps_init=1.0, eps_end=0.2, annealing_num_steps=10)
    half[-1].step(5)
    assert math.isclose(float(half[-1].eps), 0.6, abs_tol=1e-6)


class IdentityActor(TensorDictModule):
    """An actor whose logits are its input ``("uav", "raw")``."""

    group, out_name, n_actions = "uav", "logits", 5

    def __init__(self):
        super().__init__(lambda x: x, in_keys=[("uav", "raw")], out_keys=[("uav", "logits")])


def test_eps_categorical_samples_the_mixture():
    torch.manual_seed(0)
    logits = torch.log(torch.tensor([0.5, 0.3, 0.1, 0.1, 0.0]) + 1e-9).expand(40000, 1, 5)
    td = TensorDict({"uav": TensorDict({"raw": logits.clone()}, [40000, 1])}, [40000])
    probs = torch.softmax(logits[0, 0], 0)
    for eps in (0.0, 0.3, 1.0):
        policy = eps_categorical_policy(IdentityActor(), eps_init=eps)
        action = policy(td.clone())["uav", "action"]
        assert action.shape == (40000, 1) and action.dtype == torch.int64
        freq = torch.bincount(action.flatten(), minlength=5).float() / action.numel()
        torch.testing.assert_close(freq, (1 - eps) * probs + eps / 5, atol=0.01, rtol=0)
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        assert (policy(td.clone())["uav", "action"] == 0).all()
    annealed = eps_categorical_policy(IdentityActor(), eps_init=0.9, eps_end=0.3, annealing_num_steps=100)
    annealed[-1].step(50)
    assert math.isclose(float(annealed[-1].eps), 0.6, abs_tol=1e-6)
    annealed[-1].step(500)
    assert math.isclose(float(annealed[-1].eps), 0.3, abs_tol=1e-6)
    set_epsilon(TensorDictSequential(annealed, egreedy_policy(qnet())), 0.15)
    assert math.isclose(float(annealed[-1].eps), 0.15, abs_tol=1e-6)


def test_eps_categorical_policy_on_env():
    env = PredatorPreyEnv(num_envs=3, seed=1)
    actors = [HGATActor.from_env(env, group=g, hidden=H, hidden_key="actor_hidden") for g in ("predator", "prey")]
    policies = [eps_categorical_policy(a, eps_init=0.3) for a in actors]
    env = TransformedEnv(env, make_recurrent_transform(env, *actors))
    rollout = env.rollout(3, lambda td: policies[1](policies[0](td)), auto_cast_to_device=False)
    for g in ("predator", "prey"):
        assert rollout[g, "action"].shape == (3, 3, 5) and rollout[g, "action"].dtype == torch.int64
        assert rollout["next", g, "actor_hidden"].shape == (3, 3, 5, H)


# ---------------------------------------------------------------------------------------- plotting
def test_plot_attention_writes_png(tmp_path):
    env = UAVReconEnv(num_envs=2, n_uavs=20, seed=0)
    net = HGATQNet.from_env(env, group="uav", hidden=H)
    path = plot_attention(net, env.reset(), tmp_path / "uav.png", agent=3, area_size=200.0)
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    pp = PredatorPreyEnv(num_envs=1, seed=0)
    prey = HGATActor.from_env(pp, group="prey", hidden=H, comm=False)
    assert plot_attention(prey, pp.reset(), tmp_path / "prey.png", agent=1).stat().st_size > 10_000
