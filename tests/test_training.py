"""HGAT-VB training end to end on tiny worlds: learning, checkpoints, resume, CLI and config errors."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.bookkeeping import seed_everything
from torchrl_hgat.checkpoint import load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.evaluation import evaluate
from torchrl_hgat.heuristics import RandomPolicy
from torchrl_hgat.train import build_learners, resume_config, train, update

TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64", "training.warmup_frames=160",
        "training.progress=false", "training.checkpoint_every=2", "training.eval_episodes=0"]


def tiny(tmp_path, *extra):
    return parse_overrides(TINY + [f"training.out_dir={tmp_path}", *extra])


@pytest.mark.slow
def test_a_few_hundred_updates_lower_the_td_loss(tmp_path):
    """Against a fixed target (no target copy during the test), 500 updates fit the TD targets of a replay."""
    cfg = tiny(tmp_path, "algo.target_update_interval=100000")
    seed_everything(0)
    algo = get_algorithm(cfg)
    nets = algo.build_networks(cfg.env.make(num_envs=1))
    learners = build_learners(algo, nets)
    env = algo.make_env(nets, num_envs=16, seed=5)
    with torch.no_grad():
        data = env.rollout(cfg.env.episode_length, algo.policy(nets, 1.0), break_when_any_done=False).reshape(-1)
    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(data.numel()), batch_size=64)
    buffer.extend(data)
    loss = learners["uav"].loss
    before = loss(data)["loss_qvalue"].item()
    for _ in range(500):
        update(learners, buffer)
    assert loss(data)["loss_qvalue"].item() < 0.5 * before


@pytest.mark.slow
def test_training_beats_the_random_policy(tmp_path):
    torch.set_num_threads(1)
    cfg = tiny(tmp_path, "training.total_frames=4800", "training.updates_per_batch=12",
               "algo.eps_decay_frames=3200", "algo.eps_end=0.1")
    summary = train(cfg)
    assert summary["counters"]["updates"] == 12 * 30
    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    algo = get_algorithm(cfg)
    learned = evaluate(lambda n, s: algo.make_env(nets, num_envs=n, seed=100 + s),
                       lambda env: algo.policy(nets, 0.0), episodes=64)
    random = evaluate(lambda n, s: cfg.env.make(num_envs=n, seed=100 + s),
                      lambda env: RandomPolicy("uav", generator=torch.Generator().manual_seed(0)), episodes=64)
    assert learned["coverage"]["mean"] > random["coverage"]["mean"]


def test_save_load_gives_identical_actions_and_transfers_to_other_sizes(tmp_path):
    cfg = tiny(tmp_path, "training.total_frames=320", "training.updates_per_batch=2")
    summary = train(cfg)
    state = load_checkpoint(summary["checkpoint"])
    trained = load_networks(state, cfg.env.make(num_envs=1))
    reloaded = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    algo = get_algorithm(cfg)
    env = algo.make_env(trained, num_envs=4, seed=3)
    td = env.reset()
    a = algo.policy(trained, 0.0)(td.clone())[("uav", "action_value")]
    b = algo.policy(reloaded, 0.0)(td.clone())[("uav", "action_value")]
    assert torch.equal(a, b)
    bigger = get_algorithm(parse_overrides(["env.n_uavs=7", "env.n_pois=13"], base=cfg))
    env7 = bigger.make_env(trained, num_envs=2, seed=0)
    out = bigger.policy(trained, 0.0)(env7.reset())
    assert out[("uav", "action")].shape == (2, 7)


def test_resume_continues_the_counters(tmp_path):
    first = train(tiny(tmp_path, "training.total_frames=480", "training.updates_per_batch=2"))
    assert first["counters"]["frames"] == 480 and first["counters"]["updates"] == 6
    resumed = train(parse_overrides([f"training.resume={first['checkpoint']}", "training.total_frames=800"],
                                    base=resume_config(first["checkpoint"])))
    c = resumed["counters"]
    assert c["frames"] == 800 and c["iterations"] == 5 and c["updates"] == 10
    rows = [json.loads(line) for line in open(resumed["history"])]
    assert [r["frames"] for r in rows] == [160, 320, 480, 640, 800]
    with pytest.raises(ValueError, match="already reached"):
        train(parse_overrides([f"training.resume={resumed['checkpoint']}", "training.total_frames=800"],
                              base=resume_config(resumed["checkpoint"])))


def test_n_step_training_and_time_snapshots(tmp_path):
    """algo.n_steps > 1 trains on n-step transitions; training.snapshot_minutes keeps timed checkpoints."""
    summary = train(tiny(tmp_path, "training.total_frames=480", "training.updates_per_batch=2", "algo.n_steps=3",
                         "training.snapshot_minutes=0.00001"))
    assert summary["counters"]["updates"] == 6
    snapshots = sorted(tmp_path.glob("checkpoint_*min.pt"))
    assert len(snapshots) == 3  # one per collector batch: each takes longer than 0.6 ms
    assert all(load_checkpoint(p)["counters"]["frames"] in (160, 320, 480) for p in snapshots)
    with pytest.raises(ValueError, match="n_steps"):
        train(tiny(tmp_path, "algo.n_steps=0"))


def test_bad_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="env.nuavs"):
        parse_overrides(["env.nuavs=3"])
    with pytest.raises(ConfigError, match=r"model.dtype must be one of \('auto', 'fp32', 'bf16'\)"):
        parse_overrides(["model.dtype=fp16"])
    with pytest.raises(ConfigError, match="env.n_uavs must be an int"):
        parse_overrides(["env.n_uavs=many"])
    with pytest.raises(ConfigError, match="env must be one of"):
        parse_overrides(["env=starcraft"])
    with pytest.raises(ConfigError, match="key=value"):
        parse_overrides(["model.hidden"])
    with pytest.raises(ConfigError, match="unknown config section"):
        parse_overrides(["optim.lr=3"])
    assert parse_overrides(["env=predator_prey", "env.n_prey=3"]).env.n_prey == 3


def test_cli_reports_errors_with_exit_code_2(capsys, tmp_path):
    assert cli_main(["train", "env.n_uavs=0", f"training.out_dir={tmp_path}"]) == 2
    assert "env.n_uavs must be >= 1, got 0" in capsys.readouterr().err
    assert cli_main(["train", "training.frames_per_batch=100", "env.num_envs=32"]) == 2
    assert "multiple of env.num_envs" in capsys.readouterr().err
    assert cli_main(["evaluate", "--checkpoint", str(tmp_path / "none.pt"), "--episodes", "2",
                     "--out", str(tmp_path / "x.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_evaluate_cli_writes_the_promised_json(tmp_path):
    summary = train(tiny(tmp_path, "training.total_frames=160", "training.updates_per_batch=1"))
    out = tmp_path / "eval.json"
    assert cli_main(["evaluate", "--checkpoint", summary["checkpoint"], "--episodes", "5", "--epsilon", "0.3",
                     "--out", str(out), "env.n_uavs=4"]) == 0
    result = json.loads(out.read_text())
    assert set(result["metrics"]) == {"coverage", "fairness", "energy"}
    for m in result["metrics"].values():
        assert set(m) == {"mean", "std", "n"} and m["n"] == 5
    assert result["env"]["n_uavs"] == 4 and result["epsilon"] == 0.3
    assert result["command"].startswith("torchrl-hgat") and "torch" in result["versions"]
    baseline = tmp_path / "greedy.json"
    assert cli_main(["evaluate", "--baseline", "greedy", "--episodes", "3", "--out", str(baseline),
                     "env.n_uavs=3", "env.n_pois=10", "env.episode_length=10"]) == 0
    assert json.loads(baseline.read_text())["metrics"]["coverage"]["n"] == 3


@pytest.mark.slow
def test_interrupt_writes_a_checkpoint(tmp_path):
    tiny = [o for o in TINY if not o.startswith("training.checkpoint_every=")]  # each key once
    args = [sys.executable, "-m", "torchrl_hgat", "train", *tiny, f"training.out_dir={tmp_path}",
            "training.total_frames=10000000", "training.updates_per_batch=1", "training.checkpoint_every=0"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            env={**os.environ, "OMP_NUM_THREADS": "1"})
    history = tmp_path / "history.jsonl"
    for _ in range(3000):  # wait for two batches: seconds idle, minutes on a loaded machine (at most 10)
        if history.exists() and history.read_text().count("\n") >= 2 or proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 130, err.decode()[-2000:]
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    assert state["counters"]["frames"] >= 320
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] and summary["counters"]["frames"] == state["counters"]["frames"]


@pytest.mark.parametrize("logger, produced", [("csv", "logs/*/scalars/frames.csv"),
                                              ("tensorboard", "logs/*/events.out.tfevents.*"),
                                              ("wandb", "wandb/offline-run-*/run-*.wandb")])
def test_loggers_write_their_files(tmp_path, monkeypatch, logger, produced):
    monkeypatch.setenv("WANDB_SILENT", "true")
    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.delenv("WANDB_API_KEY", raising=False)  # no account: wandb must run offline
    train(tiny(tmp_path, f"training.logger={logger}", "training.total_frames=320", "training.updates_per_batch=1"))
    assert list(tmp_path.glob(produced)), sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))


def test_named_drgn_setting_is_one_word_and_table_1_stays_the_default():
    cfg = parse_overrides(["env=uav_recon_drgn"])
    assert (cfg.env.poi_distribution, cfg.env.max_speed, cfg.env.acc) == ("clustered", 4.0, 2.0)
    env = cfg.env.make(num_envs=2, seed=0)
    assert (env.poi_distribution, env.max_speed, env.acc) == ("clustered", 4.0, 2.0)
    assert parse_overrides(["env=uav_recon_drgn", "env.max_speed=6"]).env.max_speed == 6.0
    default = parse_overrides([]).env
    assert (default.name, default.poi_distribution, default.max_speed, default.acc) == ("uav_recon", "uniform", 10.0, 5.0)


def test_the_final_evaluation_runs_in_the_worlds_of_training_eval_seed(tmp_path):
    assert parse_overrides([]).training.eval_seed == 10_000
    torch.set_num_threads(1)
    cfg = tiny(tmp_path, "training.total_frames=160", "training.updates_per_batch=1", "training.eval_episodes=4",
               "training.eval_epsilon=0", "training.eval_seed=7", "training.logger=none")
    summary = train(cfg)
    nets = load_networks(load_checkpoint(summary["checkpoint"]), cfg.env.make(num_envs=1))
    for net in nets.values():
        net.eval()
    algo = get_algorithm(cfg)
    by_hand = evaluate(lambda n, s: algo.make_env(nets, num_envs=n, seed=7 + s), lambda env: algo.policy(nets, 0.0),
                       episodes=4, seed=7)
    assert summary["evaluation"] == {"epsilon": 0.0, "episodes": 4, "seed": 7, "metrics": by_hand}
