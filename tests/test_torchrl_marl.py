"""TorchRL's multi-agent baselines (algo=mappo|ippo|iql|qmix): they build, act and learn on UAV recon,
predator–prey and VMAS through the loop; GAE, QMIX's mixing and loss, and IQL's per-agent targets equal hand
computations on hand-set batches; the CLI trains one; a checkpoint refuses another N with the reason; MAPPO
learns on a tiny world."""
import json
import math
import subprocess
import sys

import pytest
import torch
from tensordict import TensorDict

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.checkpoint import load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import RandomPolicy
from torchrl_hgat.train import train
from torchrl_hgat.transforms import padded_size

ALGOS = ("mappo", "ippo", "iql", "qmix")
TINY = ["env.num_envs=8", "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160",
        "training.batch_size=64", "training.warmup_frames=0", "training.total_frames=480",
        "training.updates_per_batch=3", "training.progress=false", "training.checkpoint_every=0",
        "training.eval_episodes=0", "training.logger=none"]
ENVS = {"uav_recon": ["env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20"],
        "predator_prey": ["env=predator_prey", "env.n_predators=2", "env.n_prey=2", "env.area_size=40",
                          "env.episode_length=20"],
        "vmas": ["env=vmas", "env.scenario=discovery", "env.n_agents=3", "env.n_targets=3", "env.max_steps=20"]}
#: another N for each env, and the algorithms whose networks do not depend on it there (VMAS discovery's
#: observation has a fixed size; the padded vector grows with N)
OTHER_N = {"uav_recon": ("env.n_uavs=4", ()), "predator_prey": ("env.n_prey=3", ()),
           "vmas": ("env.n_agents=4", ("ippo", "iql"))}
LOSSES = {"mappo": ("loss_objective", "loss_critic", "loss_entropy"), "ippo": ("loss_objective", "loss_critic"),
          "iql": ("loss_qvalue",), "qmix": ("loss_qvalue",)}


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def hand_set_q(qnet) -> None:
    """Q(s, a) = a for every state and agent: zero weights, last bias 0..n_actions-1."""
    params = list(qnet.parameters())
    with torch.no_grad():
        for p in params:
            p.zero_()
        params[-1].copy_(torch.arange(qnet.n_actions, dtype=torch.float32))


@pytest.mark.parametrize("env", list(ENVS))
@pytest.mark.parametrize("algo", ALGOS)
def test_trains_acts_and_refuses_another_n(tmp_path, capsys, algo, env):
    if env == "vmas":
        pytest.importorskip("vmas", reason="VmasEntityEnv needs vmas (the dev extra)")
    cfg = parse_overrides(TINY + ENVS[env] + [f"algo={algo}", f"training.out_dir={tmp_path}"])
    summary = train(cfg)
    rows = [json.loads(line) for line in open(summary["history"])]
    groups = list(cfg.env.make(num_envs=1).group_map)
    for g in groups:
        for name in LOSSES[algo]:
            values = [r[f"train/{g}_{name}"] for r in rows]
            assert len(values) == 3 and all(math.isfinite(v) for v in values) and len(set(values)) == 3, (g, name)
    # acting: the networks read VMAS's own observation where there is one, else the padded vector
    algorithm = get_algorithm(cfg)
    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    menv = algorithm.make_env(nets, num_envs=4, seed=1)
    obs = "observation" if env == "vmas" else "padded_obs"
    with torch.no_grad():
        for policy in (algorithm.policy(nets, 0.3), algorithm.collection_policy(nets, algorithm.epsilon_at(0))):
            td = policy(menv.reset())
            for g in groups:
                spec = menv.full_action_spec[(g, "action")]
                assert td[g, "action"].shape == (4, spec.shape[-1])
                assert 0 <= td[g, "action"].min() <= td[g, "action"].max() < spec.space.n
                assert (g, obs) in td.keys(True)
    # the checkpoint at another N: a clear refusal, unless the inputs do not depend on N
    other, transfers = OTHER_N[env]
    capsys.readouterr()
    rc = cli_main(["evaluate", "--checkpoint", summary["checkpoint"], "--episodes", "2", "--out",
                   str(tmp_path / "eval.json"), other])
    if algo in transfers:
        assert rc == 0
    else:
        assert rc == 2 and "runs only at the sizes it was trained at" in capsys.readouterr().err


@pytest.mark.parametrize("scale", [1.0, 2.0])
def test_gae_of_a_three_step_batch_equals_the_hand_computation(scale):
    """Prey 1 dies in step 0 (terminal for itself), the episode is truncated after step 1 (done, not
    terminated: bootstrapped, the trace cut), step 2 bootstraps from the next state (the batch ends); rewards
    count times training.reward_scale."""
    cfg = parse_overrides(["algo=ippo", "env=predator_prey", "env.n_predators=1", "env.n_prey=2", "model.hidden=8",
                           f"training.reward_scale={scale}"])
    algo, env = get_algorithm(cfg), cfg.env.make(num_envs=1)
    nets = algo.build_networks(env, ["prey"])
    algo.make_loss("prey", nets["prey"])
    torch.manual_seed(0)
    obs = torch.randn(1, 4, 2, padded_size(env, "prey"))
    alive = torch.tensor([[[True, True], [True, False], [True, False], [True, False]]])
    reward = torch.tensor([[[0.5, -10.0], [1.0, 0.0], [-2.0, 0.0]]]).unsqueeze(-1)
    done = torch.tensor([[False, True, False]]).unsqueeze(-1)
    batch = TensorDict({"prey": {"padded_obs": obs[:, :3], "alive": alive[:, :3]},
                        "next": {"prey": {"padded_obs": obs[:, 1:], "alive": alive[:, 1:], "reward": reward},
                                 "done": done, "terminated": torch.zeros_like(done)}}, [1, 3])
    out = algo.process_batch(batch, ["prey"])
    with torch.no_grad():
        value = nets["prey"].critic(TensorDict({"prey": {"padded_obs": obs}}, [1, 4]))["prey", "state_value"][0, ..., 0]
    gamma, lmbda = cfg.algo.gamma, cfg.algo.lmbda
    expected = torch.zeros(3, 2)
    for i in range(2):
        following = 0.0
        for t in reversed(range(3)):
            ends = bool(done[0, t, 0]) or not bool(alive[0, t + 1, i])
            terminal = not bool(alive[0, t + 1, i])
            delta = scale * reward[0, t, i, 0] + gamma * (0.0 if terminal else value[t + 1, i]) - value[t, i]
            following = delta + (0.0 if ends else gamma * lmbda * following)
            expected[t, i] = following
    torch.testing.assert_close(out["prey", "advantage"][0, ..., 0], expected)
    torch.testing.assert_close(out["prey", "value_target"][0, ..., 0], expected + value[:3])
    torch.testing.assert_close(out["next", "prey", "reward"], reward)  # stored as it came
    assert out["next", "prey", "terminated"][0, :, :, 0].tolist() == [[False, True], [False, True], [False, True]]


def test_ppo_losses_skip_dead_prey():
    """IPPO (each agent's outputs read its own observation only): whatever a dead prey's entries hold, the
    three loss terms stay the same, and they would not without the mask."""
    cfg = parse_overrides(["algo=ippo", "env=predator_prey", "env.n_predators=1", "env.n_prey=2", "model.hidden=8"])
    algo, env = get_algorithm(cfg), cfg.env.make(num_envs=1)
    nets = algo.build_networks(env, ["prey"])
    loss = algo.make_loss("prey", nets["prey"])
    torch.manual_seed(0)
    d = padded_size(env, "prey")
    alive = torch.tensor([True, False]).expand(1, 6, 2)
    batch = TensorDict({"prey": {"padded_obs": torch.randn(1, 6, 2, d), "alive": alive},
                        "next": {"prey": {"padded_obs": torch.randn(1, 6, 2, d), "alive": alive,
                                          "reward": torch.randn(1, 6, 2, 1)},
                                 "done": torch.zeros(1, 6, 1, dtype=torch.bool),
                                 "terminated": torch.zeros(1, 6, 1, dtype=torch.bool)}}, [1, 6])
    with torch.no_grad():
        algo.collection_policy(nets, 0.0)(batch)
    out = algo.process_batch(batch, ["prey"]).reshape(-1)
    changed = out.clone()
    for key in ("padded_obs", "advantage", "value_target"):
        changed["prey", key][:, 1] = 10 * torch.randn_like(changed["prey", key][:, 1])
    keys = ("loss_objective", "loss_critic", "loss_entropy")
    for key in keys:
        torch.testing.assert_close(loss(out)[key], loss(changed)[key])
    loss.loss_mask_key = None
    assert all(not torch.allclose(loss(out)[key], loss(changed)[key]) for key in keys)


def test_qmix_mixes_and_learns_with_a_hand_set_mixer():
    """Q_i(s, a) = a; mixer weights |w1| = |w_final| = 1, b1 = 0, V(s) = 0.5 at embed 2:
    Q_tot = 2·elu(q_1 + q_2) + 0.5."""
    cfg = parse_overrides(["algo=qmix", "env.n_uavs=2", "env.n_pois=3", "model.hidden=8", "algo.mixing_embed_dim=2"])
    algo, env = get_algorithm(cfg), cfg.env.make(num_envs=1)
    net = algo.build_networks(env)["uav"]
    hand_set_q(net.qnet)
    mixer = net.mixer.module
    with torch.no_grad():
        for p in mixer.parameters():
            p.zero_()
        mixer.hyper_w_1.bias.fill_(1.0)
        mixer.hyper_w_final.bias.fill_(1.0)
        mixer.V[2].bias.fill_(0.5)
    d = padded_size(env, "uav")
    chosen = torch.tensor([[[1.0], [2.0]], [[-1.0], [-2.0]]])
    td = net.mixer(TensorDict({"uav": {"chosen_action_value": chosen, "padded_obs": torch.randn(2, 2, d)}}, [2]))
    torch.testing.assert_close(td["team", "uav", "chosen_action_value"],
                               torch.tensor([[6.5], [2 * (math.exp(-3) - 1) + 0.5]]))
    # the loss: world 0 goes on (target 2 + gamma * Q_tot(greedy 4, 4) = 2 + 0.95 * 16.5), world 1 terminates
    batch = TensorDict({"uav": {"padded_obs": torch.randn(2, 2, d), "action": torch.tensor([[0, 3], [1, 1]])},
                        "next": {"uav": {"padded_obs": torch.randn(2, 2, d),
                                         "reward": torch.tensor([[[1.0], [3.0]], [[2.0], [2.0]]])},
                                 "done": torch.tensor([[False], [True]]),
                                 "terminated": torch.tensor([[False], [True]])}},
                       [2])
    for team_reward, rewards in (("mean", (2.0, 2.0)), ("sum", (4.0, 4.0))):
        algo.config.team_reward = team_reward
        loss = algo.make_loss("uav", net)
        expected = ((6.5 - (rewards[0] + 0.95 * 16.5)) ** 2 + (4.5 - rewards[1]) ** 2) / 2
        torch.testing.assert_close(loss(batch)["loss_qvalue"], torch.tensor(expected))


def test_iql_targets_end_where_a_prey_dies_and_skip_the_dead():
    """Q(s, a) = a. Prey 0 lives on (target 0.5 + 0.95·4), prey 1 dies in the step (target −10), prey 2 was
    already dead (not in the loss)."""
    cfg = parse_overrides(["algo=iql", "env=predator_prey", "env.n_predators=1", "env.n_prey=3", "model.hidden=8"])
    algo, env = get_algorithm(cfg), cfg.env.make(num_envs=1)
    net = algo.build_networks(env, ["prey"])["prey"]
    hand_set_q(net)
    loss = algo.make_loss("prey", net)
    d = padded_size(env, "prey")
    batch = TensorDict({"prey": {"padded_obs": torch.randn(1, 3, d), "action": torch.tensor([[1, 2, 0]]),
                                 "alive": torch.tensor([[True, True, False]])},
                        "next": {"prey": {"padded_obs": torch.randn(1, 3, d),
                                          "alive": torch.tensor([[True, False, False]]),
                                          "reward": torch.tensor([[[0.5], [-10.0], [0.0]]])},
                                 "done": torch.tensor([[False]]), "terminated": torch.tensor([[False]])}}, [1])
    out = loss(algo.process_batch(batch, ["prey"]))
    torch.testing.assert_close(out["loss_qvalue"], torch.tensor(((1 - 4.3) ** 2 + (2 + 10.0) ** 2) / 2))


@pytest.mark.slow
def test_the_cli_trains_mappo(tmp_path):
    tiny = [o for o in TINY if not o.startswith("training.total_frames=")]  # each key once
    cmd = [sys.executable, "-m", "torchrl_hgat", "train", "algo=mappo", *tiny, *ENVS["uav_recon"],
           "training.total_frames=160", "training.threads=1", f"training.out_dir={tmp_path}"]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=900)  # a hang guard, generous for a loaded machine
    assert run.returncode == 0, run.stderr
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["config"]["algo"]["name"] == "mappo" and summary["counters"]["updates"] == 3


@pytest.mark.slow
def test_mappo_beats_the_uniform_policy_on_a_tiny_world(tmp_path):
    """9,600 frames at 3 UAVs, 10 updates of 64 per 160-frame batch (4 epochs): about twice uniform's coverage."""
    cfg = parse_overrides(TINY + ENVS["uav_recon"] + ["algo=mappo", "training.total_frames=9600",
                                                      "training.updates_per_batch=10", f"training.out_dir={tmp_path}"])
    algo = get_algorithm(cfg)
    nets = load_networks(load_checkpoint(train(cfg)["checkpoint"]), cfg.env.make(num_envs=1))
    learned = evaluate(lambda n, c: algo.make_env(nets, num_envs=n, seed=100 + c), lambda env: algo.policy(nets, 0.0),
                       episodes=64)
    uniform = evaluate(lambda n, c: cfg.env.make(num_envs=n, seed=100 + c),
                       lambda env: RandomPolicy("uav", generator=torch.Generator().manual_seed(0)), episodes=64)
    assert learned["coverage"]["mean"] > 1.5 * uniform["coverage"]["mean"]


def test_iql_with_relu_trains_exactly_as_dqn(tmp_path):
    """algo=iql is the DQN loss of algo=dqn on a Tanh MultiAgentMLP; with algo.activation=relu its network, targets
    and schedule are algo=dqn's (the paper's loss on a ReLU MultiAgentMLP), so the same seed gives the same losses."""
    common = TINY + ENVS["uav_recon"] + ["training.seed=3"]
    losses = {}
    for algo in (["algo=iql", "algo.activation=relu"], ["algo=dqn"], ["algo=iql"]):
        cfg = parse_overrides(common + algo + [f"training.out_dir={tmp_path / '_'.join(algo)}"])
        rows = [json.loads(line) for line in open(train(cfg)["history"])]
        losses[" ".join(algo)] = [r["train/uav_loss_qvalue"] for r in rows]
    assert losses["algo=iql algo.activation=relu"] == losses["algo=dqn"]
    assert losses["algo=iql"] != pytest.approx(losses["algo=dqn"], rel=1e-3)


@pytest.mark.parametrize("algo", ["iql", "qmix", "mappo", "ippo"])
def test_activation_builds_the_named_layers_and_refuses_others(algo, capsys):
    cfg = parse_overrides(TINY + ENVS["uav_recon"] + [f"algo={algo}", "algo.activation=relu"])
    nets = get_algorithm(cfg).build_networks(cfg.env.make(num_envs=1))
    layers = {type(m) for net in nets.values() for m in net.modules()}
    assert torch.nn.ReLU in layers and torch.nn.Tanh not in layers
    assert cli_main(["train", f"algo={algo}", "algo.activation=gelu"]) == 2
    assert "algo.activation" in capsys.readouterr().err
