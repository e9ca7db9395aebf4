"""The algorithm plug-in interface: registry, a new algorithm through every entry point, on-policy batches,
the shipped policies' figures, and an HGAT-AC that learns on a tiny world."""
import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from torchrl_hgat.algorithms import ALGORITHMS, get_algorithm, register
from torchrl_hgat.algorithms.hgat_vb import HGATVB, HGATVBConfig
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ALGO_CONFIGS, ConfigError, parse_overrides
from torchrl_hgat.config import option
from torchrl_hgat.evaluation import evaluate, run_episodes, summarize
from torchrl_hgat.heuristics import RandomPolicy
from torchrl_hgat.train import train

POLICIES = Path(__file__).resolve().parents[1] / "policies"
TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160", "training.progress=false", "training.checkpoint_every=0",
        "training.eval_episodes=0", "training.logger=none"]


def test_registry_maps_names_to_algorithms_and_configs():
    assert {"hgat_vb", "hgat_ac"} <= set(ALGORITHMS)
    for name, cls in ALGORITHMS.items():
        cfg = parse_overrides([f"algo={name}"])
        assert isinstance(cfg.algo, cls.config_class) and isinstance(get_algorithm(cfg), cls)
    with pytest.raises(ConfigError, match=r"algo must be one of \("):
        parse_overrides(["algo=maddpg_not_yet"])


@dataclass
class OnPolicyVBConfig(HGATVBConfig):
    """HGAT-VB trained on the batch just collected (a test of the on-policy path)."""

    name: str = option("test_on_policy_vb", "algorithm name (set with algo=NAME)")


class OnPolicyVB(HGATVB):
    """Records how many transitions the buffer holds at each update."""

    config_class = OnPolicyVBConfig
    on_policy = True
    seen: list = []

    def replay_buffer(self):
        buffer = super().replay_buffer()
        loss_of = self.make_loss

        def make_loss(group, net):
            loss = loss_of(group, net)
            forward = loss.forward
            loss.forward = lambda td: (OnPolicyVB.seen.append(len(buffer)), forward(td))[1]
            return loss

        self.make_loss = make_loss
        self.buffer = buffer
        return buffer


@pytest.fixture
def on_policy_algorithm():
    register(OnPolicyVB)
    OnPolicyVB.seen = []
    yield OnPolicyVB
    ALGORITHMS.pop("test_on_policy_vb")
    ALGO_CONFIGS.pop("test_on_policy_vb")


def test_a_new_algorithm_runs_through_train_evaluate_and_the_on_policy_path(on_policy_algorithm, tmp_path):
    cfg = parse_overrides(TINY + ["algo=test_on_policy_vb", "training.total_frames=480", "training.updates_per_batch=2",
                                  f"training.out_dir={tmp_path}"])
    summary = train(cfg)
    assert summary["counters"]["updates"] == 6
    assert isinstance(get_algorithm(checkpoint_config(load_checkpoint(summary["checkpoint"]))), OnPolicyVB)
    out = tmp_path / "eval.json"
    assert cli_main(["evaluate", "--checkpoint", summary["checkpoint"], "--episodes", "3", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["metrics"]["coverage"]["n"] == 3


def test_on_policy_buffer_holds_only_the_last_batch(on_policy_algorithm, tmp_path):
    cfg = parse_overrides(TINY + ["algo=test_on_policy_vb", "training.total_frames=480", "training.updates_per_batch=2",
                                  "training.batch_size=32", f"training.out_dir={tmp_path}"])
    algo = get_algorithm(cfg)
    buffer = algo.replay_buffer()
    nets = algo.build_networks(cfg.env.make(num_envs=1))
    from torchrl_hgat.train import build_learners, update

    learners = build_learners(algo, nets)
    env = algo.make_env(nets, seed=0)
    for _ in range(3):
        with torch.no_grad():
            batch = env.rollout(20, algo.collection_policy(nets, 0.5), break_when_any_done=False)
        buffer.extend(batch.exclude(("uav", "action_value"), ("uav", "chosen_action_value")).reshape(-1))
        update(learners, buffer)
        update(learners, buffer)
        buffer.empty()  # what the loop does for an on-policy algorithm
    assert OnPolicyVB.seen == [160] * 6 and len(buffer) == 0


def _greedy_figures(name: str, num_envs: int = 8, seed: int = 123) -> dict:
    """Greedy figures of the shipped policy ``name`` (a path under policies/)."""
    state = load_checkpoint(POLICIES / name)
    cfg = checkpoint_config(state)
    algo = get_algorithm(cfg)
    nets = load_networks(state, cfg.env.make(num_envs=1))
    metrics = summarize(run_episodes(algo.make_env(nets, num_envs=num_envs, seed=seed), algo.policy(nets, 0.0)))
    return {k: v["mean"] for k, v in metrics.items()}


@pytest.mark.slow
def test_committed_checkpoints_evaluate_to_the_same_figures_twice_in_one_process():
    """Exact on every machine: the same seed gives the same figures within a process."""
    assert _greedy_figures("uav_recon_n20.pt") == _greedy_figures("uav_recon_n20.pt")


# The shipped policy's figures (8 seeded worlds, epsilon = 0), computed on an AMD EPYC (AVX512-BF16). Another CPU kind
# rounds some fp32 sums differently, a greedy argmax at a near-tie flips, and the trajectory after it differs by up
# to about a thousandth. The tolerance, 0.01, is ten times that spread and a fifth of the smallest gap between two
# methods that the reports rank (0.05), so a changed network, env or loader still fails.
COMMITTED_FIGURES = {"uav_recon_n20.pt": {"coverage": 0.3787708580493927, "fairness": 0.3954475224018097,
                                          "energy": 0.534923791885376}}
ACROSS_CPU_KINDS = 0.01


@pytest.mark.parametrize("name", list(COMMITTED_FIGURES))
def test_committed_checkpoints_evaluate_to_their_figures_on_this_machine(name):
    figures = _greedy_figures(name)
    for metric, expected in COMMITTED_FIGURES[name].items():
        assert figures[metric] == pytest.approx(expected, abs=ACROSS_CPU_KINDS), metric


def test_seeded_actor_critic_outputs_on_a_fixed_state():
    """Network outputs, no trajectory: a seeded HGAT-AC's, which differ across CPU kinds only by the order of fp32
    sums (a sum of K = 256 terms in another order moves by up to about K * 2**-24 of its terms' magnitude)."""
    torch.manual_seed(0)
    cfg = parse_overrides(["algo=hgat_ac", "model.dtype=fp32", "model.hidden=256"])
    nets = get_algorithm(cfg).build_networks(cfg.env.make(num_envs=1))
    td = cfg.env.make(num_envs=2, seed=5).reset()
    with torch.no_grad():
        logits = nets["uav"].actor(td.clone())["uav", "logits"]
        q = nets["uav"].critic(td.clone())["uav", "action_value"]
    torch.testing.assert_close(logits[0, 0], torch.tensor([-0.07334792613983154, 0.02488810382783413,
                                                           -0.07661110162734985, 0.03522244840860367,
                                                           0.019711071625351906]), rtol=1e-4, atol=1e-6)
    torch.testing.assert_close(q[1, :3].sum(-1), torch.tensor([-0.1109088659286499, -0.1563194990158081,
                                                               -0.13344208896160126]), rtol=1e-4, atol=1e-6)


@pytest.mark.slow
def test_hgat_ac_beats_the_uniform_policy_on_a_tiny_world(tmp_path):
    torch.set_num_threads(1)
    cfg = parse_overrides(TINY + ["algo=hgat_ac", "training.total_frames=4800", "training.updates_per_batch=12",
                                  "algo.eps_decay_frames=3200", "algo.eps_end=0.1", f"training.out_dir={tmp_path}"])
    summary = train(cfg)
    rows = [json.loads(line) for line in open(summary["history"])]
    assert min(r["train/uav_entropy"] for r in rows if "train/uav_entropy" in r) > 0.1  # no collapse
    algo = get_algorithm(cfg)
    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    learned = evaluate(lambda n, c: algo.make_env(nets, num_envs=n, seed=100 + c), lambda env: algo.policy(nets, 0.0),
                       episodes=64)
    uniform = evaluate(lambda n, c: cfg.env.make(num_envs=n, seed=100 + c),
                       lambda env: RandomPolicy("uav", generator=torch.Generator().manual_seed(0)), episodes=64)
    assert learned["coverage"]["mean"] > 1.15 * uniform["coverage"]["mean"]


def test_the_loop_and_its_users_never_name_an_algorithm():
    """The trainer, evaluation, tournament and CLI reach algorithms through the registry only."""
    root = Path(__file__).resolve().parents[1] / "torchrl_hgat"
    for name in ("train.py", "evaluation.py", "tournament.py", "cli.py", "checkpoint.py", "bookkeeping.py"):
        text = (root / name).read_text()
        for word in ("hgat_vb", "hgat_ac", "HGATVB", "HGATAC", "ActorCritic", "HGATQNet", "HGATActor"):
            assert word not in text, f"{name} names {word}"


@pytest.mark.parametrize("name", ["dqn", "dgn", "hama", "maddpg", "mappo", "ippo", "iql", "qmix"])
def test_fp32_only_algorithms_refuse_bf16_and_build_fp32_networks_under_auto(name, tmp_path, monkeypatch):
    with pytest.raises(ValueError, match=rf"model.dtype=bf16: algo={name} runs in fp32 only.*model.dtype=fp32 or auto"):
        train(parse_overrides([f"algo={name}", *TINY, "model.dtype=bf16", "training.total_frames=160",
                               f"training.out_dir={tmp_path}"]))
    monkeypatch.setattr("torchrl_hgat.config.model.resolve_dtype", lambda dtype, device="cpu": "bf16")
    algorithm = get_algorithm(parse_overrides([f"algo={name}", "model.dtype=auto"]))
    assert not algorithm.bf16 and algorithm.model_kwargs()["dtype"] == "fp32"


def test_hgat_algorithms_take_the_resolved_dtype(monkeypatch):
    monkeypatch.setattr("torchrl_hgat.config.model.resolve_dtype", lambda dtype, device="cpu": "bf16")
    for name in ("hgat_vb", "hgat_ac"):
        algorithm = get_algorithm(parse_overrides([f"algo={name}", "model.dtype=auto"]))
        assert algorithm.bf16 and algorithm.model_kwargs()["dtype"] == "bf16"
        nets = algorithm.build_networks(parse_overrides(["env.n_uavs=3", "env.n_pois=5"]).env.make(num_envs=1))
        assert all(m.dtype == "bf16" for m in nets["uav"].modules() if hasattr(m, "_autocast"))


@pytest.mark.parametrize("name", sorted(n for n, cls in ALGORITHMS.items()
                                         if cls.__module__.startswith("torchrl_hgat.algorithms")))
def test_every_algorithm_runs_the_egocentric_frame_or_refuses_it(name, capsys, tmp_path):
    args = ["train", f"algo={name}", "model.frame=egocentric", *TINY, "training.total_frames=160",
            "training.updates_per_batch=1", f"training.out_dir={tmp_path}"]
    if name in ("hgat_vb", "hgat_ac"):
        assert cli_main(args) == 0
        assert load_checkpoint(tmp_path / "checkpoint.pt")["config"]["model"]["frame"] == "egocentric"
    else:
        assert cli_main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"model.frame=egocentric: algo={name} has networks that read absolute" in err[0]


def test_a_config_stored_before_the_frame_existed_is_absolute():
    from torchrl_hgat.config import from_dict, to_dict

    old = to_dict(parse_overrides([]))
    del old["model"]["frame"]
    assert from_dict(old).model.frame == "absolute"
