"""Sweeps on Ray (``--backend ray``): on a local Ray instance of 2 CPUs a 4-run sweep gives the summaries,
histories and evaluations the local launcher gives, never more runs at once than CPUs; a run whose worker is killed
goes back to the queue and finishes from its checkpoint while a run of a bad config fails alone; a node that does
not see ``--out`` trains in a scratch folder and its files come back; runs that collect on Ray, or that no node
could hold, are refused in one line.

One Ray instance serves the module (its start-up is a good part of these tests' time); where it does not start
within ``RAY_START_TIMEOUT_S`` (conftest.py) the tests are skipped with the reason.
"""
import contextlib
import importlib.util
import io
import json
import os
import signal
import tempfile
import threading
import time
from pathlib import Path

import pytest
import torch

from torchrl_hgat import train as train_module
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.experiments import Run, sweep_plan
from torchrl_hgat.experiments.launch import launch_config, launch_plan
from torchrl_hgat.experiments.ray_launch import train_on_ray
from torchrl_hgat.plots import read_history

TINY = ["env.n_uavs=4", "env.n_pois=12", "env.area_size=80", "env.episode_length=20", "env.num_envs=4",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=80", "training.batch_size=32",
        "training.warmup_frames=80", "training.updates_per_batch=2", "training.total_frames=160",
        "training.checkpoint_every=1", "training.eval_episodes=0", "training.logger=none"]


def sweep_argv(out, *extra):
    return ["sweep", "--grid", "training.lr=1e-3,3e-4", "--seeds", "2", "--set", *TINY, "--episodes", "4",
            "--epsilons", "0.3", "--workers", "0", "--out", str(out), *extra]


def run_cli(argv) -> str:
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli_main(argv) == 0
    return printed.getvalue()


def seeded(row: dict) -> dict:
    """A history row without its clock readings."""
    return {k: v for k, v in row.items() if k not in ("seconds", "frames_per_second") and not k.startswith("time/")}


def plan(out, total_frames: int, *extra) -> tuple[Run, dict]:
    """The one run of ``TINY`` at ``total_frames`` (and ``extra``), with what ``train_on_ray`` takes of it."""
    runs, configs = sweep_plan([], [o for o in TINY if "total_frames" not in o]
                               + [f"training.total_frames={total_frames}", *extra], 1)
    (run,) = runs
    cfg = launch_config(run, configs[run.point], out)
    return run, cfg


@pytest.fixture(scope="module")
def swept(tmp_path_factory, ray_instance):
    """The same 2-point x 2-seed sweep through the local launcher (in this process) and through Ray."""
    torch.set_num_threads(1)
    local, on_ray = tmp_path_factory.mktemp("local"), tmp_path_factory.mktemp("ray")
    run_cli(sweep_argv(local))
    return local, on_ray, run_cli(sweep_argv(on_ray, "--backend", "ray"))


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_sweep_on_ray_gives_the_local_launchers_summaries_and_evaluations(swept):
    local, on_ray, printed = swept
    assert "training 4 of 4 runs (0 resumed), one Ray actor each" in printed
    running = [0]  # runs under way after each line: never more than the 2 CPUs
    for line in printed.splitlines():
        running.append(running[-1] + line.startswith("  started training") - (" finished training " in line))
    assert max(running) <= 2 and running[-1] == 0
    names = sorted(p.name for p in (local / "runs").iterdir())
    assert len(names) == 4 and names == sorted(p.name for p in (on_ray / "runs").iterdir())
    host = os.uname().nodename
    for name in names:
        assert f"started training {name} on {host}" in printed and f"finished training {name} on {host}" in printed
        a, b = (json.loads((out / "runs" / name / "summary.json").read_text()) for out in (local, on_ray))
        assert a["counters"]["frames"] == b["counters"]["frames"] == 160
        assert a["counters"]["updates"] == b["counters"]["updates"]
        assert [seeded(r) for r in read_history(local / "runs" / name / "history.jsonl")] \
            == [seeded(r) for r in read_history(on_ray / "runs" / name / "history.jsonl")]
        assert (on_ray / "runs" / name / "checkpoint.pt").is_file()
        a, b = (json.loads((out / "evals" / f"{name}_eps0.3.json").read_text()) for out in (local, on_ray))
        assert a["metrics"] == b["metrics"]
    a, b = (json.loads((out / "sweep.json").read_text()) for out in (local, on_ray))
    assert [p["evaluations"] for p in a["points"]] == [p["evaluations"] for p in b["points"]] and not b["failed"]
    assert not list(on_ray.glob(".ray-launch-*"))  # the marker is removed
    again = run_cli(sweep_argv(on_ray, "--backend", "ray"))
    assert "training 0 of 4 runs (0 resumed)" in again and "started training" not in again


def pid_of_train(folder: Path) -> int | None:
    """The process training into ``folder`` (``python -m torchrl_hgat train ... training.out_dir=FOLDER``)."""
    for proc in Path("/proc").iterdir():
        try:
            argv = (proc / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"train" in argv and f"training.out_dir={folder}".encode() in argv:
            return int(proc.name)
    return None


def parent_of(pid: int) -> int:
    status = Path(f"/proc/{pid}/status").read_text()
    return int(next(line for line in status.splitlines() if line.startswith("PPid:")).split()[1])


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_killed_worker_resumes_its_run_from_its_checkpoint_and_a_bad_config_fails_alone(tmp_path, ray_instance,
                                                                                           capsys):
    if not Path("/proc/self/status").exists():
        pytest.skip("finds the worker's process through /proc")
    run, cfg = plan(tmp_path, 2400)
    bad = Run("bad__seed-0", run.point, (*run.overrides, "model.hiden=3"), 0)  # fails in its own process
    runs, launch = [run, bad], {run.name: cfg, bad.name: launch_config(bad, cfg, tmp_path)}
    plans = {r.name: launch_plan(r, launch[r.name], tmp_path) for r in runs}
    folder = run.folder(tmp_path).resolve()
    killed = []

    def kill_after_the_first_checkpoint():
        while not (folder / "checkpoint.pt").exists():
            time.sleep(0.05)
        pid = pid_of_train(folder)
        worker = parent_of(pid)
        os.kill(worker, signal.SIGKILL)  # the run's Ray worker; its train process dies with it
        killed.append(worker)

    killer = threading.Thread(target=kill_after_the_first_checkpoint, daemon=True)
    killer.start()
    failed = train_on_ray(runs, launch, plans, tmp_path)
    killer.join(timeout=60)
    printed = capsys.readouterr().out
    assert killed and list(failed) == ["bad__seed-0"] and failed["bad__seed-0"].startswith("exit code 2; see ")
    assert "unknown config key 'model.hiden'" in (bad.folder(tmp_path) / "train.log").read_text()
    assert f"lost training {run.name} (ActorDiedError): queued again from its checkpoint at " in printed
    assert "(retry 1 of 3)" in printed and f"finished training {run.name}" in printed
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["counters"]["frames"] == 2400 and summary["config"]["training"]["resume"] == str(
        folder / "checkpoint.pt")
    frames = [r["frames"] for r in read_history(folder / "history.jsonl")]  # a batch after the checkpoint: twice
    assert frames[-1] == 2400 and sorted(set(frames)) == list(range(80, 2401, 80))
    assert pid_of_train(folder) is None


@pytest.mark.slow
@pytest.mark.timeout(600)
def test_a_node_without_the_drivers_folder_trains_in_scratch_and_its_files_come_back(swept, tmp_path, capsys):
    local, _, _ = swept
    name = "training.lr-1e-3__seed-0"  # the local sweep's run, then one batch longer
    folder, scratch = tmp_path / "runs" / name, Path(tempfile.gettempdir()) / "torchrl-hgat-ray"
    for frames, state in ((160, "new"), (240, "resume")):
        run, cfg = plan(tmp_path, frames, "training.lr=1e-3")
        run = Run(name, run.point, run.overrides, 0)
        cfg = launch_config(run, cfg, tmp_path)
        plans = {name: launch_plan(run, cfg, tmp_path)}
        assert plans[name][0] == state
        assert train_on_ray([run], {name: cfg}, plans, tmp_path, shared=False) == {}
        summary = json.loads((folder / "summary.json").read_text())
        assert summary["counters"]["frames"] == frames and summary["checkpoint"] == str(folder / "checkpoint.pt")
        assert not [p for p in scratch.glob("*/summary.json") if str(folder) in p.read_text()]
    assert f"started training {name} (resumed at 160 of 240 frames) on " in capsys.readouterr().out
    rows = [seeded(r) for r in read_history(folder / "history.jsonl")]
    assert [r["frames"] for r in rows] == [80, 160, 240]
    assert rows[:2] == [seeded(r) for r in read_history(local / "runs" / name / "history.jsonl")]


def test_runs_that_collect_on_ray_are_refused_in_one_line(tmp_path):
    if importlib.util.find_spec("ray") is None:
        pytest.skip('needs ray: pip install -e ".[ray]"')
    run, cfg = plan(tmp_path, 160, "collector.backend=ray", "collector.num_workers=2")
    with pytest.raises(ConfigError, match=r"^--backend ray trains each run on one Ray actor, which cannot hold Ray "
                                          r"collector workers of its own \(collector.backend=ray in base__seed-0\)"):
        train_on_ray([run], {run.name: cfg}, {}, tmp_path)
    assert not (tmp_path / "runs").exists()


@pytest.mark.slow
@pytest.mark.timeout(600)  # the Ray instance's start-up
def test_runs_that_no_node_can_hold_are_refused_in_one_line(tmp_path, ray_instance):
    run, _ = plan(tmp_path, 160)
    cfg = parse_overrides([*run.train_overrides(tmp_path), "training.device=cuda"])  # the instance has no GPU
    plans = {run.name: ("new", 0, run.train_overrides(tmp_path))}
    with pytest.raises(ConfigError, match=r"^run base__seed-0 asks for 1 GPU; the Ray cluster has 0: start a node"):
        train_on_ray([run], {run.name: cfg}, plans, tmp_path)
    assert not list(tmp_path.glob(".ray-launch-*")) and not (tmp_path / "runs").exists()
