"""Ctrl-C (SIGINT) and SIGTERM at every stage: what was written stays, the exit code is 130 or 143, no traceback,
and the printed command continues (the quickstart's --resume after a finished training goes on to the evaluation)."""
import json
import os
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from torchrl_hgat.cli import main as cli_main

ROOT = Path(__file__).resolve().parents[1]
TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=32",
        "training.warmup_frames=160", "training.updates_per_batch=1", "training.logger=none", "training.threads=1"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": str(ROOT)}

#: runs examples/quickstart.py on a tiny world; argv[1] names the stage at which it prints "MARKER <stage>" and
#: waits for a signal (none: it runs through)
DRIVER = r'''
import importlib.util, sys, time
import torchrl_hgat.train as training
stage, args = sys.argv[1], sys.argv[2:]
spec = importlib.util.spec_from_file_location("quickstart", sys.argv[0].rsplit("/", 1)[0] + "/examples/quickstart.py")
qs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(qs)
real_parse = qs.parse_overrides

def tiny(items, base=None, **kw):
    if items and items[0] == "model.hidden=128":  # the quickstart's config: a tiny world and network
        items = ["model.hidden=16", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60",
                 "training.updates_per_batch=1", "training.batch_size=32", "training.progress=false", *items[1:]]
    return real_parse(items, base, **kw)

def wait(name):
    print("MARKER", name, flush=True)
    while True:
        time.sleep(0.05)

def hold(name, real):
    def held(*a, **k):
        wait(name)
    return held

qs.parse_overrides = tiny
if stage == "training":
    real_log = training._Training.log
    def log(self, batch):
        real_log(self, batch)
        print("MARKER training", flush=True)
        while not self.stop:
            time.sleep(0.05)
    training._Training.log = log
for name, attr in (("evaluation", "evaluate_checkpoint"), ("plotting", "plot_metric_bars"), ("gif", "rollout_gif")):
    if stage == name:
        setattr(qs, attr, hold(name, getattr(qs, attr)))
sys.argv = ["examples/quickstart.py", *args]
qs.main()
'''


def _sigint_as_at_a_terminal() -> None:
    """In the child before it starts: Ctrl-C's default action, whatever this process inherited (a test run started
    in the background has SIGINT ignored, and Python then installs no KeyboardInterrupt for it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def start(argv, tmp_path):
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path,
                            preexec_fn=_sigint_as_at_a_terminal)


def signal_at(proc, marker: str, signum, ready=None) -> tuple[int, str, str]:
    """Send ``signum`` once ``proc`` prints a line starting with ``marker`` (and then, if given, once ``ready()`` is
    true); its exit code, stdout and stderr."""
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if line.startswith(marker):
            for _ in range(6000):  # at most 10 minutes, in steps of 0.1 s
                if ready is None or ready() or proc.poll() is not None:
                    break
                time.sleep(0.1)
            proc.send_signal(signum)
            break
    out, err = proc.communicate(timeout=900)
    return proc.returncode, "".join(seen) + out, err


def quickstart(tmp_path, stage: str, *args) -> list[str]:
    """The driver's command line: the quickstart held at ``stage``, one evaluation episode, into ``tmp_path/qs``."""
    code = DRIVER.replace('sys.argv[0].rsplit("/", 1)[0]', repr(str(ROOT)))
    return [sys.executable, "-c", code, stage, "--episodes", "1", "--out", str(tmp_path / "qs"), *args]


@pytest.mark.slow
@pytest.mark.timeout(1800)
@pytest.mark.parametrize("stage, signum", [("training", signal.SIGTERM), ("evaluation", signal.SIGINT),
                                           ("plotting", signal.SIGTERM), ("gif", signal.SIGINT)])
def test_the_quickstart_stops_at_every_stage_with_what_it_has(tmp_path, stage, signum):
    frames = "6400" if stage == "training" else "3200"
    out = tmp_path / "qs"
    code, printed, err = signal_at(start(quickstart(tmp_path, stage, "--frames", frames), tmp_path), "MARKER", signum)
    assert f"MARKER {stage}" in printed and code == 128 + signum and "Traceback" not in err, err[-3000:]
    assert err.strip().splitlines()[-1].strip() == shlex.join(
        ["python", "examples/quickstart.py", "--frames", frames, "--out", str(out), "--episodes", "1", "--resume"])
    assert (out / "run" / "checkpoint.pt").is_file() and (out / "training.png").is_file()
    assert (out / "results.json").is_file() == (stage == "gif")  # written once every policy is evaluated
    if stage in ("training", "evaluation"):  # --resume goes on: the rest of the training, or straight to the rest
        done = subprocess.run(quickstart(tmp_path, "none", "--frames", frames, "--resume"), capture_output=True,
                              text=True, env=ENV, cwd=tmp_path, timeout=900)
        assert done.returncode == 0, done.stderr[-3000:]
        assert ("training is complete (3200 frames" in done.stdout) == (stage == "evaluation")
        results = json.loads((out / "results.json").read_text())
        assert results["counters"]["frames"] == int(frames) and (out / "episode.gif").is_file()


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_train_stopped_by_sigterm_prints_the_command_that_resumes_it(tmp_path):
    argv = [sys.executable, "-m", "torchrl_hgat", "train", *TINY, "training.out_dir=run", "training.progress=false",
            "training.total_frames=100000000", "training.checkpoint_every=0", "training.eval_episodes=0"]
    proc = start(argv, tmp_path)
    history = tmp_path / "run" / "history.jsonl"
    while proc.poll() is None and not (history.is_file() and history.read_text().count("\n") >= 1):
        time.sleep(0.2)  # until the first batch is logged
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 143 and "Traceback" not in err, err[-2000:]
    assert err.strip().splitlines()[-1] == ("torchrl-hgat: interrupted: to continue: torchrl-hgat train "
                                            "training.resume=run/checkpoint.pt")
    frames = json.loads((tmp_path / "run" / "summary.json").read_text())["counters"]["frames"]
    resumed = subprocess.run([sys.executable, "-m", "torchrl_hgat", "train", "training.resume=run/checkpoint.pt",
                              f"training.total_frames={frames + 160}"], capture_output=True, text=True, env=ENV,
                             cwd=tmp_path, timeout=600)
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert json.loads((tmp_path / "run" / "summary.json").read_text())["counters"]["frames"] == frames + 160


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_a_sweep_stopped_passes_the_stop_on_and_prints_the_command_that_continues(tmp_path):
    sets = [o for o in TINY if not o.startswith("training.threads=")]  # the launcher sets it
    argv = [sys.executable, "-m", "torchrl_hgat", "sweep", "--seeds", "1", "--set", *sets,
            "training.total_frames=100000000", "training.checkpoint_every=0", "training.eval_episodes=0",
            "--episodes", "2", "--epsilons", "0", "--workers", "1", "--out", "sweep"]
    # the run under way has logged a batch (its stop handler is in place) before the sweep is stopped
    logged = lambda: any(p.stat().st_size for p in (tmp_path / "sweep" / "runs").glob("*/history.jsonl"))  # noqa: E731
    code, printed, err = signal_at(start(argv, tmp_path), "  started training", signal.SIGINT, ready=logged)
    assert code == 130 and "Traceback" not in err, err[-2000:]
    summaries = [json.loads(p.read_text()) for p in (tmp_path / "sweep" / "runs").glob("*/summary.json")]
    assert len(summaries) == 1 and summaries[0]["interrupted"]  # the stop reached the run, which wrote its checkpoint
    assert err.strip().splitlines()[-1] == ("torchrl-hgat: interrupted: the finished runs and evaluations stay in "
                                            "sweep, the interrupted runs resume from their checkpoints; to continue: "
                                            "torchrl-hgat " + shlex.join(argv[3:]))
    assert not any(line.startswith("  [1/1] FAILED") for line in printed.splitlines())


@pytest.mark.parametrize("command, argv, expected", [
    ("evaluate", ["evaluate", "--baseline", "random", "--episodes", "3", "env.n_uavs=3"],
     "nothing written (the figures need every episode); to run it again: torchrl-hgat evaluate --baseline random "
     "--episodes 3 env.n_uavs=3"),
    ("tournament", ["tournament", "--predators", "random", "--prey", "heuristic", "--episodes", "2"],
     "nothing written (the figures need every episode); to run it again: torchrl-hgat tournament --predators random "
     "--prey heuristic --episodes 2"),
])
def test_a_stop_in_evaluate_or_tournament_says_how_to_run_it_again(monkeypatch, capsys, command, argv, expected):
    import torchrl_hgat.evaluation as evaluation
    import torchrl_hgat.tournament as tournament

    def stopped(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(evaluation, "run_episodes", stopped)
    monkeypatch.setattr(tournament, "play", stopped)
    assert cli_main(argv) == 130
    assert capsys.readouterr().err.strip() == f"torchrl-hgat: interrupted: {expected}"


@pytest.mark.parametrize("module, argv", [
    ("torchrl_hgat.reproduce", ["reproduce", "--frames", "320", "--out", "rep", "--only", "hgat_vb"]),
    ("torchrl_hgat.experiments", ["sweep", "--seeds", "1", "--set", *[o for o in TINY if "threads" not in o],
                                  "--out", "rep"]),
])
def test_a_stop_in_reproduce_or_sweep_says_the_same_command_continues(tmp_path, monkeypatch, capsys, module, argv):
    import importlib

    def stopped(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(importlib.import_module(module), argv[0], stopped)
    assert cli_main(argv) == 130
    assert capsys.readouterr().err.strip() == (
        "torchrl-hgat: interrupted: the finished runs and evaluations stay in rep, the interrupted runs resume from "
        "their checkpoints; to continue: torchrl-hgat " + shlex.join(argv))


def test_a_stop_in_the_final_evaluation_of_train_keeps_the_training_and_says_how_to_evaluate(tmp_path, monkeypatch,
                                                                                              capsys):
    import torchrl_hgat.train as training

    def stopped(self):
        raise KeyboardInterrupt

    monkeypatch.setattr(training._Training, "evaluate", stopped)
    out = tmp_path / "run"
    assert cli_main(["train", *TINY, f"training.out_dir={out}", "training.total_frames=160", "training.progress=false",
                     "training.eval_episodes=5"]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"torchrl-hgat: interrupted: training is complete; to evaluate its checkpoint: torchrl-hgat evaluate "
        f"--checkpoint {out / 'checkpoint.pt'} --episodes 5 --epsilon 0.3 --seed 10000")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["counters"]["frames"] == 160 and not summary["interrupted"] and "evaluation" not in summary
