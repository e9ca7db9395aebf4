"""Egocentric inputs (model.frame=egocentric): equivariance, dense = sparse, border features, bf16,
training and transfer, old checkpoints."""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides, to_dict
from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv, squared_distance
from torchrl_hgat.modules import HGATActor, HGATCritic, HGATQNet
from torchrl_hgat.modules.frame import EgocentricFrame
from torchrl_hgat.modules.networks import _HGATModule
from torchrl_hgat.train import check_config, train

H = 16
OUT_KEY = {HGATQNet: "action_value", HGATCritic: "action_value", HGATActor: "logits"}


def uav_world(uav, poi, obs=15.0, comm=30.0, hidden=None):
    """A UAV-recon TensorDict from states ``uav [B,N,4]``, ``poi [B,n,2]``, masks from distances."""
    B, N, n = uav.shape[0], uav.shape[1], poi.shape[1]
    d_uu, d_up = squared_distance(uav[..., :2], uav[..., :2]), squared_distance(uav[..., :2], poi)
    group = {"state": uav, "obs_mask": TensorDict({"uav": d_uu < obs ** 2, "poi": d_up < obs ** 2}, [B, N]),
             "comm_mask": TensorDict({"uav": d_uu < comm ** 2}, [B, N])}
    if hidden is not None:
        group["hidden"] = hidden
    return TensorDict({"uav": TensorDict(group, [B, N]), "poi": TensorDict({"state": poi}, [B, n])}, [B])


def random_world(B=3, N=8, n=14, lo=150.0, side=100.0, seed=0):
    """Entities uniform in ``[lo, lo + side]²``, velocities in [-5, 5], a random GRU state."""
    g = torch.Generator().manual_seed(seed)
    uav = torch.cat([torch.rand(B, N, 2, generator=g) * side + lo, (torch.rand(B, N, 2, generator=g) - 0.5) * 10], -1)
    poi = torch.rand(B, n, 2, generator=g) * side + lo
    return uav_world(uav, poi, hidden=torch.randn(B, N, H, generator=g))


def build(cls, env, seed=0, **config):
    torch.manual_seed(seed)
    return cls.from_env(env, group="uav", hidden=H, heads=4, **config)


def outputs(net, td):
    out = net(td.clone())
    return out["uav", OUT_KEY[type(net)]], out["next", "uav", "hidden"]


def translated(td, shift):
    """Every entity of every world moved by ``shift [2]``, the masks unchanged."""
    moved = td.clone()
    moved["uav", "state"][..., :2] += shift
    moved["poi", "state"] += shift
    return moved


# ------------------------------------------------------------------------------------------- equivariance
@pytest.mark.parametrize("cls", [HGATQNet, HGATActor, HGATCritic])
@pytest.mark.parametrize("attention", ["dense", "sparse"])
def test_translation_far_from_the_borders_leaves_egocentric_outputs_unchanged(cls, attention):
    env = UAVReconEnv(area_size=400.0)  # entities in [150, 250]², moved by at most 60: always > R = 15 from a wall
    td = random_world()
    ego = build(cls, env, frame="egocentric", attention=attention, n_hops=2)
    absolute = build(cls, env, frame="absolute", attention=attention, n_hops=2, normalize_states=True)
    for shift in (torch.tensor([60.0, -40.0]), torch.tensor([-33.3, 51.7])):
        for a, b in zip(outputs(ego, translated(td, shift)), outputs(ego, td)):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=0)
        moved, base = outputs(absolute, translated(td, shift))[0], outputs(absolute, td)[0]
        assert (moved - base).abs().max() > 1e-3


def test_a_lone_agent_feels_the_walls_only_within_the_sensing_range():
    """An agent that observes and hears only itself: its output depends on its position only through the walls."""
    env = UAVReconEnv(area_size=200.0)  # obs_range 15
    net = build(HGATQNet, env, frame="egocentric")
    uav = torch.tensor([[[100.0, 100.0, 3.0, -2.0]]])
    poi = torch.tensor([[[0.0, 200.0]]])  # far from the agent: not observed

    def q(x, y):
        state = uav.clone()
        state[0, 0, :2] = torch.tensor([x, y])
        return outputs(net, uav_world(state, poi, hidden=torch.zeros(1, 1, H)))[0]

    centre = q(100.0, 100.0)
    for x, y in [(15.0, 15.0), (185.0, 185.0), (40.0, 170.0), (160.0, 60.0)]:  # >= R from every wall
        torch.testing.assert_close(q(x, y), centre, atol=0, rtol=0)
    for x, y in [(5.0, 100.0), (100.0, 195.0)]:  # within R of a wall
        assert not torch.allclose(q(x, y), centre)


# ---------------------------------------------------------------------------------------- dense = sparse
def _check_dense_equals_sparse(dense, sparse, td, group):
    sparse.load_state_dict(dense.state_dict())
    key = (group, OUT_KEY[type(dense)])
    out_d, out_s = dense(td.clone()), sparse(td.clone())
    torch.testing.assert_close(out_s[key], out_d[key], atol=1e-5, rtol=0)
    if dense.gru:
        torch.testing.assert_close(out_s["next", group, dense.hidden_key], out_d["next", group, dense.hidden_key],
                                   atol=1e-5, rtol=0)
    out_d[key].square().sum().backward()
    out_s[key].square().sum().backward()
    for (name, p_d), p_s in zip(dense.named_parameters(), sparse.parameters()):
        assert p_d.grad is not None and p_d.grad.isfinite().all(), name
        torch.testing.assert_close(p_s.grad, p_d.grad, atol=1e-5, rtol=1e-5, msg=name)


@pytest.mark.parametrize("cls", [HGATQNet, HGATActor, HGATCritic])
@pytest.mark.parametrize("comm,obs_hgat,n_hops", [(True, True, 1), (True, True, 2), (False, True, 1), (True, False, 1)])
def test_dense_and_sparse_egocentric_give_the_same_outputs_and_gradients(cls, comm, obs_hgat, n_hops):
    """Dense masks from the data against neighbour lists rebuilt from the states (env.masks=none)."""
    kw = dict(num_envs=3, n_uavs=7, n_pois=11, area_size=40.0, seed=1)
    dense_env, sparse_env = UAVReconEnv(masks="dense", **kw), UAVReconEnv(masks="none", **kw)
    td = dense_env.reset()
    td["uav", "action"] = torch.randint(0, 5, (3, 7), generator=torch.Generator().manual_seed(1))
    td = dense_env.step(td)["next"]
    td["uav", "hidden"] = torch.randn(3, 7, H, generator=torch.Generator().manual_seed(2))
    config = dict(frame="egocentric", comm=comm, obs_hgat=obs_hgat, n_hops=n_hops)
    dense, sparse = build(cls, dense_env, **config), build(cls, sparse_env, seed=1, **config)
    assert not dense.sparse and sparse.sparse
    _check_dense_equals_sparse(dense, sparse, td, "uav")


def test_dense_and_sparse_egocentric_agree_with_empty_rows_and_isolated_agents():
    env = UAVReconEnv(area_size=100.0)
    td = random_world(B=3, N=7, n=11, lo=0.0, side=60.0, seed=4)
    td["uav", "obs_mask", "poi"][1] = False  # nobody sees a PoI in world 1
    for key in [("uav", "obs_mask", "uav"), ("uav", "comm_mask", "uav")]:
        td[key][0, 3] = False  # an isolated agent: hears and observes nobody, itself included
        td[key][0, :, 3] = False
    for cls in (HGATQNet, HGATActor):
        dense = build(cls, env, frame="egocentric", attention="dense", n_hops=2)
        sparse = build(cls, env, frame="egocentric", attention="sparse", n_hops=2)
        _check_dense_equals_sparse(dense, sparse, td, "uav")


def test_predator_prey_egocentric_dense_equals_sparse_with_dead_prey():
    """Two agent groups with different max speeds: Δv in the receiver's units; dead prey in no mask."""
    env = PredatorPreyEnv(num_envs=2, seed=0)
    alive = torch.ones(2, 5, dtype=torch.bool)
    alive[0, 1] = False
    td = env.reset(TensorDict({"prey": TensorDict({"alive": alive}, [2, 5])}, [2]), set_state=True)
    for group in ("predator", "prey"):
        torch.manual_seed(0)
        dense = HGATQNet.from_env(env, group=group, hidden=H, frame="egocentric", attention="dense")
        sparse = HGATQNet.from_env(env, group=group, hidden=H, frame="egocentric", attention="sparse")
        _check_dense_equals_sparse(dense, sparse, td, group)


@pytest.mark.parametrize("scenario,kwargs,groups,unit", [
    ("discovery", dict(n_agents=4, n_targets=6), ["agent"], 0.35),  # the lidar range
    ("simple_tag", dict(num_adversaries=2, num_good_agents=2, num_landmarks=2), ["adversary", "agent"], 1.0),
])  # simple_tag observes everything (infinite range): R is the half side of VMAS's [-1, 1] world
def test_vmas_egocentric_dense_equals_sparse(scenario, kwargs, groups, unit):
    pytest.importorskip("vmas")
    from torchrl_hgat.envs import VmasEntityEnv

    env = VmasEntityEnv(scenario, num_envs=3, seed=0, max_steps=5, **kwargs)
    td = env.reset()
    for group in groups:
        torch.manual_seed(0)
        dense = HGATQNet.from_env(env, group=group, hidden=H, frame="egocentric", attention="dense")
        sparse = HGATQNet.from_env(env, group=group, hidden=H, frame="egocentric", attention="sparse")
        assert dense.core.frame.sensing_range == pytest.approx(unit)
        _check_dense_equals_sparse(dense, sparse, td, group)


# ------------------------------------------------------------------------------------------ the features
def test_border_and_relative_features_on_a_hand_built_world():
    """A 100 × 100 world, R = 15: distances to the walls / R clipped to [0, 1]; Δp / R, |Δp| / R, Δv / v_max."""
    env = UAVReconEnv(area_size=100.0, obs_range=15.0, max_speed=10.0)
    frame = build(HGATQNet, env, frame="egocentric").core.frame
    uav = torch.tensor([[5.0, 20.0, 2.0, 0.0],  # 5 from x = 0, 20 from y = 0
                        [100.0, 92.5, -1.0, 4.0],  # on x = 100, 7.5 from y = 100
                        [50.0, 50.0, 0.0, 0.0]])  # far from every wall
    expected = torch.tensor([[0.2, 0.0, 1 / 3, 1.0, 1.0, 1.0],
                             [-0.1, 0.4, 1.0, 0.0, 1.0, 0.5],
                             [0.0, 0.0, 1.0, 1.0, 1.0, 1.0]])  # (vx, vy) / 10, then x−0, 100−x, y−0, 100−y over 15
    torch.testing.assert_close(frame.features("uav", uav), expected)
    torch.testing.assert_close(frame.features("poi", torch.tensor([[97.0, 3.0]])),
                               torch.tensor([[1.0, 0.2, 0.2, 1.0]]))
    receiver, sender = torch.tensor([10.0, 20.0, 2.0, 0.0]), torch.tensor([16.0, 28.0, -1.0, 4.0])
    torch.testing.assert_close(frame.relative(receiver, sender, "uav"),
                               torch.tensor([6 / 15, 8 / 15, 10 / 15, -0.3, 0.4]))  # |(6, 8)| = 10
    torch.testing.assert_close(frame.relative(receiver, torch.tensor([1.0, 32.0]), "poi"),
                               torch.tensor([-9 / 15, 12 / 15, 1.0]))  # |(−9, 12)| = 15
    torch.testing.assert_close(frame.relative(receiver, sender, None), torch.tensor([6 / 15, 8 / 15, 10 / 15]))


def test_world_bounds_come_from_the_state_scale_and_the_range_falls_back_to_the_half_side():
    """VMAS-style bounds [−1, 1]² (loc 0, scale 1) and no finite range: R = the half side, 1."""
    scale = {"agent": (torch.zeros(4), torch.tensor([1.0, 1.0, 2.0, 2.0])), "landmark": (torch.zeros(2), torch.ones(2))}
    frame = EgocentricFrame("agent", {"agent": 4, "landmark": 2}, scale, None)
    assert frame.sensing_range == 1.0
    torch.testing.assert_close(frame.features("agent", torch.tensor([-0.75, 0.5, 1.0, -2.0])),
                               torch.tensor([0.5, -1.0, 0.25, 1.0, 1.0, 0.5]))
    near = EgocentricFrame("agent", {"agent": 4}, scale, 0.35)
    torch.testing.assert_close(near.border("agent", torch.tensor([-0.9, 0.5])), torch.tensor([0.1 / 0.35, 1, 1, 1]))
    with pytest.raises(ValueError, match="state scale"):
        EgocentricFrame("agent", {"agent": 4, "target": 2}, scale, 0.35)


def test_egocentric_network_reads_no_absolute_position():
    env = UAVReconEnv()
    net = build(HGATQNet, env, frame="egocentric")
    enc = net.core.encoders.encoders
    assert enc["uav"][0].in_features == 6 and enc["poi"][0].in_features == 4  # (v, 4 borders) and (4 borders)
    assert not net.scaled_groups  # the frame scales its own features
    assert set(net.core.obs.layer.rel_key_value) == {"uav", "poi"} and "uav" in net.core.comm.hops[0].rel_key_value
    absolute = build(HGATQNet, env)
    assert not any("rel_key_value" in k for k in absolute.state_dict())
    with pytest.raises(ValueError, match="frame must be one of"):
        build(HGATQNet, env, frame="polar")
    with pytest.raises(ValueError, match="needs state_scale"):
        HGATQNet("uav", {"uav": 4, "poi": 2}, ["uav", "poi"], hidden=H, frame="egocentric")


# ------------------------------------------------------------------------------------------------- bf16
@pytest.mark.parametrize("attention", ["dense", "sparse"])
def test_bf16_egocentric_is_finite_and_close_to_fp32(attention):
    env = UAVReconEnv(area_size=100.0)
    td = random_world(B=4, N=6, n=10, lo=0.0, side=60.0, seed=5)
    fp32 = build(HGATQNet, env, frame="egocentric", attention=attention)
    bf16 = build(HGATQNet, env, frame="egocentric", attention=attention, dtype="bf16")
    bf16.load_state_dict(fp32.state_dict())
    q32, q16 = outputs(fp32, td)[0], outputs(bf16, td)[0]
    assert q16.dtype == torch.float32 and q16.isfinite().all()
    assert (q16 - q32).abs().max() < 0.05 * q32.abs().max() + 1e-2
    assert not torch.equal(q16, q32)
    q16.sum().backward()
    assert all(p.grad.isfinite().all() for p in bf16.parameters())


# ---------------------------------------------------------------------------------- config, training, transfer
TINY = ["env.num_envs=8", "env.n_uavs=5", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=32",
        "training.warmup_frames=160", "training.progress=false", "training.eval_episodes=0",
        "training.total_frames=480", "training.updates_per_batch=3", "training.threads=1", "model.frame=egocentric"]


def test_frame_option_and_checkpoints_without_it():
    assert parse_overrides([]).model.frame == "auto"
    assert parse_overrides(["model.frame=absolute"]).model.frame == "absolute"
    assert parse_overrides(["model.frame=egocentric"]).model.frame == "egocentric"
    with pytest.raises(ConfigError, match="model.frame must be one of"):
        parse_overrides(["model.frame=polar"])
    old = to_dict(parse_overrides(["model.frame=egocentric"]))
    del old["model"]["frame"]  # a config stored before the field existed
    assert checkpoint_config({"config": old}).model.frame == "absolute"


@pytest.mark.parametrize("overrides, expected", [
    *[([f"algo={a}"], "egocentric") for a in ("hgat_vb", "hgat_ac")],
    *[([f"algo={a}"], "absolute") for a in ("dqn", "dgn", "hama", "maddpg", "mappo", "ippo", "iql", "qmix")],
    (["algo=dqn", "model=hgat"], "egocentric"), (["algo=mappo", "model=hgat"], "egocentric"),
    (["algo=ippo", "model=mlp", "critic_model=hgat"], "egocentric"),
    (["algo=hgat_vb", "model.frame=absolute"], "absolute")])
def test_the_auto_frame_is_egocentric_where_the_networks_read_it(overrides, expected):
    cfg = parse_overrides([*overrides, "env.n_uavs=3", "env.n_pois=5", "model.hidden=16", "model.dtype=fp32"])
    algorithm = check_config(cfg)
    assert algorithm.frame() == expected and algorithm.model_kwargs()["frame"] == expected
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    frames = {m.frame for net in nets.values() for m in net.modules() if isinstance(m, _HGATModule)}
    assert frames <= {expected} and (expected == "absolute" or frames)


@pytest.mark.parametrize("algo, expected", [("hgat_vb", "egocentric"), ("dqn", "absolute")])
def test_a_run_in_the_auto_frame_says_which_and_its_checkpoint_loads_in_it(tmp_path, capsys, algo, expected):
    tiny = [o for o in TINY if not o.startswith(("model.frame", "training.total_frames", "training.updates_per_batch"))]
    assert cli_main(["train", f"algo={algo}", *tiny, "training.total_frames=160", "training.updates_per_batch=1",
                     f"training.out_dir={tmp_path}"]) == 0
    assert f"model.frame=auto -> {expected}" in capsys.readouterr().err
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    assert state["config"]["model"]["frame"] == "auto"
    nets = load_networks(state, checkpoint_config(state).env.make(num_envs=1))
    assert {m.frame for net in nets.values() for m in net.modules() if isinstance(m, _HGATModule)} <= {expected}


@pytest.mark.parametrize("algo", ["hgat_vb", "hgat_ac"])
def test_egocentric_training_runs_and_a_policy_trained_at_5_evaluates_at_10(tmp_path, algo):
    cfg = parse_overrides([*TINY, f"algo={algo}", f"training.out_dir={tmp_path}"])
    summary = train(cfg)
    assert summary["counters"]["updates"] == 3 * 3  # 3 batches of 160 frames, 3 updates each
    rows = [json.loads(line) for line in Path(summary["history"]).read_text().splitlines()]
    losses = [v for row in rows for k, v in row.items() if "loss" in k and isinstance(v, (int, float))]
    assert losses and all(math.isfinite(v) for v in losses)
    state = load_checkpoint(summary["checkpoint"])
    assert checkpoint_config(state).model.frame == "egocentric"
    nets = load_networks(state, cfg.env.make(num_envs=1))
    assert {m.frame for net in nets.values() for m in net.modules() if isinstance(m, _HGATModule)} == {"egocentric"}
    out = tmp_path / "n10.json"
    assert cli_main(["evaluate", "--checkpoint", summary["checkpoint"], "--episodes", "2", "--epsilon", "0",
                     "--out", str(out), "env.n_uavs=10", "env.n_pois=20", "env.area_size=85"]) == 0
    result = json.loads(out.read_text())
    assert result["env"]["n_uavs"] == 10 and 0 <= result["metrics"]["coverage"]["mean"] <= 1


@pytest.mark.parametrize("overrides", [["algo=hgat_vb"], ["algo=hgat_ac"], ["algo=hgat_vb", "env=predator_prey"]],
                         ids=["hgat_vb", "hgat_ac", "hgat_vb_pp"])
def test_old_absolute_checkpoints_still_load(overrides, tmp_path):
    """A checkpoint written before ``model.frame`` existed (no such field; absolute networks) loads as absolute."""
    from torchrl_hgat.algorithms import get_algorithm
    from torchrl_hgat.checkpoint import save_checkpoint

    cfg = parse_overrides([*overrides, "model.frame=absolute", f"model.hidden={H}"])
    nets = get_algorithm(cfg).build_networks(cfg.env.make(num_envs=1))
    config = to_dict(cfg)
    del config["model"]["frame"]
    path = save_checkpoint(tmp_path / "old.pt", {"config": config,
                                                 "networks": {g: n.state_dict() for g, n in nets.items()}})
    state = load_checkpoint(path)
    cfg = checkpoint_config(state)
    assert cfg.model.frame == "absolute"
    env = cfg.env.make(num_envs=2, seed=0)
    td = env.reset()
    for group, net in load_networks(state, env).items():
        modules = [m for m in net.modules() if isinstance(m, _HGATModule)]
        assert modules and all(m.frame == "absolute" for m in modules)
        for m in modules:
            assert m(td.clone())[group, m.out_name].isfinite().all()
