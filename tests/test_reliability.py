"""What a user meets on a bad path, a bad value, a busy machine or an interrupted run: one line and
exit code 2 before any work, a stop with a checkpoint, counters that match an uninterrupted run, timers."""
import json
import os
import signal
import subprocess
import sys

import pytest
import torch

from torchrl_hgat import bookkeeping
from torchrl_hgat import train as train_module
from torchrl_hgat.checkpoint import load_checkpoint
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.train import resume_config, train

TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160", "training.updates_per_batch=4", "training.total_frames=640",
        "training.progress=false", "training.checkpoint_every=0", "training.eval_episodes=0", "training.logger=none",
        "training.threads=1", "algo.eps_hold_frames=0", "algo.eps_decay_frames=640", "algo.eps_end=0.1"]
UNWRITABLE = "/proc/torchrl_hgat_test/x"  # /proc takes no new folders, even for root


def tiny(tmp_path, *extra):
    return parse_overrides(TINY + [f"training.out_dir={tmp_path}", *extra])


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return train(tiny(tmp_path_factory.mktemp("run"), "training.total_frames=320"))["checkpoint"]


def one_line_error(capsys, argv, expected):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("torchrl-hgat: error:"), err
    assert expected in err, err


def test_paths_are_checked_before_any_work(capsys, tmp_path, checkpoint):
    one_line_error(capsys, ["train", *TINY, f"training.out_dir={UNWRITABLE}"],
                   f"training.out_dir '{UNWRITABLE}' cannot be created: ")
    (tmp_path / "file").write_text("")
    one_line_error(capsys, ["train", *TINY, f"training.out_dir={tmp_path / 'file'}"],
                   "it exists and is not a folder")
    one_line_error(capsys, ["evaluate", "--checkpoint", checkpoint, "--episodes", "2", "--out", f"{UNWRITABLE}.json"],
                   "the folder of --out")
    one_line_error(capsys, ["evaluate", "--checkpoint", checkpoint, "--episodes", "2", "--out", str(tmp_path)],
                   f"--out '{tmp_path}' cannot be written: it is a folder")
    one_line_error(capsys, ["evaluate", "--checkpoint", str(tmp_path), "--episodes", "2"], "is a folder, not a file")
    one_line_error(capsys, ["export", checkpoint, str(tmp_path)], f"out '{tmp_path}' cannot be written: it is a folder")
    one_line_error(capsys, ["export", checkpoint, f"{UNWRITABLE}.pt"], "the folder of out")
    one_line_error(capsys, ["export", str(tmp_path / "missing.pt"), str(tmp_path / "p.pt")], "does not exist")
    one_line_error(capsys, ["train", f"resume={tmp_path}"], "training.resume")
    one_line_error(capsys, ["tournament", "--predators", "random", "--prey", "random", "--episodes", "1",
                            "--out", f"{UNWRITABLE}.json"], "the folder of --out")
    one_line_error(capsys, ["reproduce", "--frames", "160", "--out", UNWRITABLE], f"--out '{UNWRITABLE}' cannot be created")
    one_line_error(capsys, ["reproduce", "--frames", "160", "--out", str(tmp_path / "rep"), "--bound",
                            str(tmp_path / "no_table.md")], "--bound")
    assert not (tmp_path / "rep").exists() or not any((tmp_path / "rep").iterdir())


@pytest.mark.parametrize("item, expected", [
    ("training.lr=inf", "training.lr must be a finite number, got inf"),
    ("training.lr=nan", "training.lr must be a finite number, got nan"),
    ("env.area_size=inf", "env.area_size must be a finite number, got inf"),
    ("training.reward_scale=-inf", "training.reward_scale must be a finite number, got -inf"),
    ("training.out_dir=", "training.out_dir must not be empty"),
    ("training.device=", "training.device must not be empty"),
])
def test_non_finite_and_empty_values_are_refused_with_the_key(capsys, item, expected):
    with pytest.raises(ConfigError, match=expected):
        parse_overrides([item])
    one_line_error(capsys, ["train", item], expected)


def test_an_empty_resume_and_ray_address_mean_none():
    cfg = parse_overrides(["training.resume=", "collector.ray_address="])
    assert cfg.training.resume == "" and cfg.collector.ray_address == ""


@pytest.mark.parametrize("argv, module, extra", [
    (["train", "logger=wandb"], "wandb", "wandb"),
    (["train", "logger=tensorboard"], "tensorboard", "tensorboard"),
    (["train", "env=vmas"], "vmas", "vmas"),
])
def test_a_missing_extra_is_named(capsys, monkeypatch, tmp_path, argv, module, extra):
    monkeypatch.setitem(sys.modules, module, None)  # `import module` fails as if it were not installed
    one_line_error(capsys, [*argv, f"training.out_dir={tmp_path}"], f'pip install -e ".[{extra}]"')
    assert not (tmp_path / "history.jsonl").exists()


def test_a_non_finite_loss_stops_with_a_checkpoint_from_before_its_batch(tmp_path, monkeypatch, capsys):
    update, calls = train_module.update, []

    def update_then_overflow(learners, buffer, reward_scale, grad_clip, watch):
        calls.append(1)
        if len(calls) == 6:  # the second batch's second update: rewards * 1e38 overflow the squared TD error
            reward_scale = 1e38
        return update(learners, buffer, reward_scale, grad_clip, watch)

    monkeypatch.setattr(train_module, "update", update_then_overflow)
    assert cli_main(["train", *TINY, f"training.out_dir={tmp_path}"]) == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert "the 'uav' loss turned non-finite" in err and "in batch 2:" in err and "training.lr" in err, err
    state = load_checkpoint(tmp_path / "checkpoint.pt")  # as after the first batch
    assert state["counters"]["updates"] == 4 and state["counters"]["frames"] == 160
    for tensor in state["networks"]["uav"].values():
        assert torch.isfinite(tensor).all()
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert "non-finite" in summary["stopped"]


def test_an_interrupted_and_resumed_run_ends_with_the_counters_of_an_uninterrupted_one(tmp_path, monkeypatch):
    whole = train(tiny(tmp_path / "whole"))["counters"]
    update, calls = train_module.update, []

    def update_then_sigint(*args, **kwargs):
        calls.append(1)
        if len(calls) == 6:  # the second of the 4 updates of the second batch
            os.kill(os.getpid(), signal.SIGINT)
        return update(*args, **kwargs)

    monkeypatch.setattr(train_module, "update", update_then_sigint)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(tmp_path / "cut"))
    state = load_checkpoint(tmp_path / "cut" / "checkpoint.pt")  # rolled back to the end of the first batch
    assert state["counters"]["updates"] == 4 and state["counters"]["frames"] == 160
    monkeypatch.setattr(train_module, "update", update)
    ckpt = tmp_path / "cut" / "checkpoint.pt"
    resumed = train(parse_overrides([f"training.resume={ckpt}"], base=resume_config(ckpt)))["counters"]
    for key in ("frames", "updates", "iterations", "episodes"):
        assert resumed[key] == whole[key], key


def test_timers_add_up_to_each_batch_and_the_summary_has_rates(tmp_path):
    summary = train(tiny(tmp_path))
    rows = [json.loads(line) for line in open(summary["history"])]
    for row in rows:
        parts = row["time/collect"] + row["time/store"] + row["time/update"]
        assert 0.95 * row["time/batch"] <= parts <= row["time/batch"]
        assert row["time/collect_policy"] + row["time/collect_env"] + row["time/collect_other"] == \
            pytest.approx(row["time/collect"])
        assert min(row["time/collect_policy"], row["time/collect_env"], row["time/collect_other"]) >= 0
        update_parts = sum(row[f"time/update_{k}"] for k in ("snapshot", "sample", "forward", "backward", "optim"))
        assert update_parts <= row["time/update"] + 1e-9
        if row["updates"]:
            assert update_parts >= 0.95 * row["time/update"]
    c = summary["counters"]
    assert summary["throughput"]["frames_per_second"] == pytest.approx(c["frames"] / c["train_seconds"])
    assert summary["throughput"]["updates_per_second"] == pytest.approx(c["updates"] / c["train_seconds"])


def test_auto_threads_take_the_idle_cores(monkeypatch):
    cores = os.cpu_count() or 1
    assert bookkeeping.choose_threads(3) == (3, "training.threads=3")
    previous = torch.get_num_threads()
    try:
        torch.set_num_threads(max(2, cores))
        monkeypatch.setattr(bookkeeping, "busy_cores", lambda: float(cores))
        threads, why = bookkeeping.choose_threads(0)
        assert threads == 1 and f"keep {cores:.1f} of {cores} cores busy" in why
        monkeypatch.setattr(bookkeeping, "busy_cores", lambda: 0.0)
        assert bookkeeping.choose_threads(0)[0] == max(2, cores)
        monkeypatch.setattr(bookkeeping, "busy_cores", lambda: None)
        assert bookkeeping.choose_threads(0)[0] == max(2, cores)
    finally:
        torch.set_num_threads(previous)


@pytest.mark.skipif(not os.path.exists("/proc/stat"), reason="busy_cores reads /proc/stat (Linux)")
def test_busy_cores_sees_a_spinning_process():
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        busy = bookkeeping.busy_cores(0.5)
    finally:
        spinner.kill()
        spinner.wait()
    assert busy is not None and 0.5 <= busy <= (os.cpu_count() or 1) + 0.05
