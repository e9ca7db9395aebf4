"""The paper's padded-vector input (PaddedObservation) and the DQN baseline on it (algo=dqn)."""
import json

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs

from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv
from torchrl_hgat.train import train
from torchrl_hgat.transforms import PaddedObservation, padded_size


def test_padded_vector_puts_each_observed_entity_in_its_slot():
    # 3 UAVs, 2 PoIs; UAV 0 observes UAV 2 and PoI 1; UAV 1 observes nobody; UAV 2 observes UAV 0 and PoI 0.
    uav = torch.tensor([[[1.0, 2.0, 3.0, 4.0], [5.0, 6.0, 7.0, 8.0], [9.0, 10.0, 11.0, 12.0]]])
    poi = torch.tensor([[[20.0, 21.0], [30.0, 31.0]]])
    obs_uav = torch.tensor([[[True, False, True], [False, True, False], [True, False, True]]])
    obs_poi = torch.tensor([[[False, True], [False, False], [True, False]]])
    td = TensorDict({"uav": TensorDict({"state": uav, "obs_mask": TensorDict({"uav": obs_uav, "poi": obs_poi}, [1, 3])},
                                       [1, 3]),
                     "poi": TensorDict({"state": poi}, [1, 2])}, [1])
    padded = PaddedObservation(["uav"], {"uav": ["uav", "poi"]}).padded(td, "uav")[0]
    z4, z2 = [0.0] * 4, [0.0] * 2
    expected = torch.tensor([
        [1, 2, 3, 4, *z4, 9, 10, 11, 12, *z2, 30, 31],  # own; companions UAV 1 (unseen), UAV 2; PoI 0 (unseen), PoI 1
        [5, 6, 7, 8, *z4, *z4, *z2, *z2],  # own; companions UAV 0, UAV 2; no PoI
        [9, 10, 11, 12, 1, 2, 3, 4, *z4, 20, 21, *z2],  # own; companions UAV 0, UAV 1 (unseen); PoI 0
    ], dtype=torch.float32)
    torch.testing.assert_close(padded, expected)


@pytest.mark.parametrize("make", [lambda: UAVReconEnv(num_envs=3, n_uavs=5, n_pois=7, area_size=40, seed=0),
                                  lambda: PredatorPreyEnv(num_envs=3, n_predators=2, n_prey=3, seed=0)])
def test_padded_observation_is_a_torchrl_transform_at_reset_and_step(make):
    env = make()
    tenv = TransformedEnv(env, PaddedObservation.from_env(env))
    check_env_specs(tenv)
    td = tenv.rollout(4, break_when_any_done=False)
    for a in env.group_map:
        assert td[a, "padded_obs"].shape == (3, 4, env.full_observation_spec[(a, "state")].shape[-2],
                                             padded_size(env, a))
        assert torch.isfinite(td["next", a, "padded_obs"]).all()


TINY = ["algo=dqn", "env.num_envs=8", "env.episode_length=20", "model.hidden=32", "model.dtype=fp32",
        "training.frames_per_batch=160", "training.batch_size=32", "training.warmup_frames=160",
        "training.total_frames=640", "training.updates_per_batch=3", "training.progress=false",
        "training.checkpoint_every=0", "training.eval_episodes=2", "training.logger=none"]


@pytest.mark.parametrize("algo", ["dqn", "dgn", "maddpg", "hama"])
@pytest.mark.parametrize("env", [["env.n_uavs=3", "env.n_pois=10", "env.area_size=60"],
                                 ["env=predator_prey", "env.n_predators=2", "env.n_prey=2", "env.area_size=40"]])
def test_baselines_train_on_both_envs_with_finite_changing_losses(tmp_path, env, algo):
    summary = train(parse_overrides(TINY + env + [f"algo={algo}", f"training.out_dir={tmp_path}"]))
    rows = [json.loads(line) for line in open(summary["history"])]
    losses = {k: [r[k] for r in rows if k in r] for k in rows[-1] if k.endswith(("_loss_qvalue", "_loss_critic"))}
    assert losses and all(len(v) == 4 and all(torch.isfinite(torch.tensor(v))) and len(set(v)) == 4
                          for v in losses.values())


def test_dqn_runs_only_at_the_size_it_was_trained_at(tmp_path, capsys):
    summary = train(parse_overrides(TINY + ["env.n_uavs=3", "env.n_pois=10", "env.area_size=60",
                                            f"training.out_dir={tmp_path}"]))
    assert cli_main(["evaluate", "--checkpoint", summary["checkpoint"], "--episodes", "2"]) == 0
    assert cli_main(["evaluate", "--checkpoint", summary["checkpoint"], "--episodes", "2", "env.n_uavs=4"]) == 2
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "torchrl-hgat: error: dqn's 'uav' network has a fixed input size: it runs only at the sizes it was trained at "
        "(n_uavs=3, n_pois=10) and cannot run at n_uavs=4; evaluate it at those, or train an HGAT network, which "
        "takes any number of agents (docs/team_size.md)")


def test_dgn_ignores_agents_outside_its_communication_range():
    from torchrl_hgat.algorithms.q_networks import DGNQNet

    torch.manual_seed(0)
    net = DGNQNet("uav", n_inputs=6, n_actions=5, hidden=16, heads=4, depth=2)
    x = torch.randn(2, 4, 6)
    # agents 0 and 1 hear each other, agent 2 hears agent 3 and back; every agent hears itself
    mask = torch.eye(4, dtype=torch.bool).expand(2, 4, 4).clone()
    mask[:, 0, 1] = mask[:, 1, 0] = mask[:, 2, 3] = mask[:, 3, 2] = True
    td = TensorDict({"uav": TensorDict({"padded_obs": x, "comm_mask": TensorDict({"uav": mask}, [2, 4])}, [2, 4])}, [2])
    q = net(td.clone())["uav", "action_value"]
    moved = td.clone()
    moved["uav", "padded_obs"][:, 3] += 5.0  # agent 3 is outside agent 0's and 1's range (two hops too)
    q2 = net(moved)["uav", "action_value"]
    torch.testing.assert_close(q2[:, :2], q[:, :2])
    assert not torch.allclose(q2[:, 2:], q[:, 2:])
    td["uav", "comm_mask", "uav"][:] = False  # empty rows: finite, not NaN
    assert torch.isfinite(net(td)["uav", "action_value"]).all()


def test_maddpg_actors_are_per_agent_and_its_critic_input_grows_with_n():
    from torchrl_hgat.algorithms import get_algorithm

    sizes = {}
    for n in (3, 5):
        cfg = parse_overrides(["algo=maddpg", f"env.n_uavs={n}", "env.n_pois=4", "model.hidden=16"])
        net = get_algorithm(cfg).build_networks(cfg.env.make(num_envs=1))["uav"]
        actor_weights = [p for name, p in net.actor.named_parameters() if name.endswith("weight")]
        assert actor_weights[0].shape[0] == n  # one set of weights per agent (share_params=False)
        critic_in = [p for name, p in net.critic.named_parameters() if name.endswith("weight")][0]
        assert critic_in.dim() == 2  # the agents' critics share parameters
        sizes[n] = critic_in.shape[-1]
    # the centralised critic reads every agent's padded vector and one-hot action
    assert sizes[3] == 3 * (4 + 2 * 4 + 4 * 2 + 5) and sizes[5] == 5 * (4 + 4 * 4 + 4 * 2 + 5)


def replay_and_loss(overrides):
    """``(algorithm, nets, 3 steps of 4 worlds as flat transitions, the uav loss)`` for ``overrides``."""
    from torchrl_hgat.algorithms import get_algorithm

    cfg = parse_overrides([*overrides, "model.hidden=16", "env.num_envs=4"])
    algo = get_algorithm(cfg)
    nets = algo.build_networks(cfg.env.make(num_envs=1))
    env = algo.make_env(nets, seed=0)
    with torch.no_grad():
        data = env.rollout(3, algo.collection_policy(nets, 0.5), break_when_any_done=False).reshape(-1)
    return algo, nets, data, algo.make_loss("uav", nets["uav"])


def test_maddpg_loss_terms_reach_only_their_networks():
    _, _, data, loss = replay_and_loss(["algo=maddpg", "env.n_uavs=3", "env.n_pois=4"])
    out = loss(data)
    for name, own, other in (("loss_actor", loss.actor_network_params, loss.critic_network_params),
                             ("loss_critic", loss.critic_network_params, loss.actor_network_params)):
        own_grads = torch.autograd.grad(out[name], list(own.values(True, True)), retain_graph=True, allow_unused=True)
        other_grads = torch.autograd.grad(out[name], list(other.values(True, True)), retain_graph=True,
                                          allow_unused=True)
        assert any(g is not None and g.abs().sum() > 0 for g in own_grads), name
        assert all(g is None or (g == 0).all() for g in other_grads), name
    assert torch.isfinite(torch.stack([out[k] for k in loss.out_keys])).all()


def test_hama_ignores_the_communication_mask_and_runs_at_any_size():
    from torchrl_hgat.algorithms import get_algorithm

    cfg = parse_overrides(["algo=hama", "env.n_uavs=4", "env.n_pois=6", "model.hidden=16", "model.dtype=fp32"])
    algo = get_algorithm(cfg)
    nets = algo.build_networks(cfg.env.make(num_envs=1))
    td = algo.make_env(nets, num_envs=2, seed=0).reset()
    logits = nets["uav"].actor(td.clone())["uav", "logits"]
    td["uav", "comm_mask", "uav"] = ~td["uav", "comm_mask", "uav"]
    torch.testing.assert_close(nets["uav"].actor(td.clone())["uav", "logits"], logits)
    bigger = get_algorithm(parse_overrides(["env.n_uavs=9"], base=cfg))
    out = bigger.policy(nets, 0.0)(bigger.make_env(nets, num_envs=2, seed=1).reset())
    assert out["uav", "action"].shape == (2, 9)


def test_dgn_temporal_relation_regulariser():
    from torchrl_hgat.algorithms import get_algorithm

    algo, nets, data, loss = replay_and_loss(["algo=dgn", "env.n_uavs=4", "env.n_pois=6", "env.area_size=30",
                                              "algo.relation_coef=0.5"])
    cfg = algo.cfg
    out = loss(data)
    assert out["loss_relation"].item() > 0 and out["loss_relation"].requires_grad
    # the next observations equal to the current ones and the target equal to the online network: KL = 0
    same = data.clone()
    same["next"].update(data.select("uav").clone())
    assert loss(same)["loss_relation"].item() == pytest.approx(0.0, abs=1e-6)
    # off by default: 0, and DQN's loss unchanged
    plain = get_algorithm(parse_overrides(["algo.relation_coef=0"], base=cfg)).make_loss("uav", nets["uav"])
    out0 = plain(data)
    assert out0["loss_relation"].item() == 0.0
    torch.testing.assert_close(out0["loss_qvalue"], out["loss_qvalue"])
