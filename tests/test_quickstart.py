"""examples/quickstart.py, the README's first command, at a tiny budget: Ctrl-C leaves the curves and a
checkpoint and says how to go on; --resume goes on to the planned frames and writes every output."""
import json
import os
import runpy
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "examples" / "quickstart.py"


@pytest.mark.slow
@pytest.mark.timeout(1800)  # a hang guard: about two minutes idle
def test_ctrl_c_keeps_what_it_has_and_resume_finishes(tmp_path):
    out = tmp_path / "qs"
    argv = [sys.executable, str(SCRIPT), "--frames", "9600", "--episodes", "2", "--out", str(out)]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
    history = out / "run" / "history.jsonl"
    for _ in range(6000):  # until the second batch is logged (at most 20 minutes)
        if history.exists() and history.read_text().count("\n") >= 2 or proc.poll() is not None:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=600)
    err = err.decode()
    assert proc.returncode == 130, err[-2000:]
    assert "--resume" in err and "Traceback" not in err, err[-2000:]
    assert (out / "training.png").is_file() and (out / "run" / "checkpoint.pt").is_file()
    assert not (out / "results.json").exists()

    done = subprocess.run([*argv, "--resume"], capture_output=True, text=True, env=env, timeout=1200)
    assert done.returncode == 0, done.stderr[-2000:]
    results = json.loads((out / "results.json").read_text())
    assert results["counters"]["frames"] == 9600
    assert results["counters"]["updates"] == 3 * 128  # every batch updates (warm-up = one batch); a cut one is redone
    config = results["config"]
    assert (config["algo"]["name"], config["training"]["lr"], config["algo"]["target_update_interval"],
            config["model"]["frame"], config["model"]["hidden"], config["algo"]["eps_decay_frames"]) == (
        "hgat_vb", 3e-3, 200, "auto", 128, 4800)  # HGAT-VB's defaults, epsilon over half the frames
    assert list(results["results"]) == ["HGAT-VB (eps=0.3)", "HGAT-VB (eps=0)", "random", "greedy heuristic",
                                        "shipped (eps=0.3)", "shipped (eps=0)"]
    assert results["shipped_frames"] == 160_000
    assert "training longer: the shipped policy, these settings at 160,000 frames, covers " in done.stdout
    for name in ("training.png", "evaluation.png", "episode.gif"):
        assert (out / name).is_file(), name


@pytest.mark.parametrize("args, expected", [(["--frames", "100"], "--frames must be a positive multiple of 3200"),
                                            (["--episodes", "0"], "--episodes must be >= 1"),
                                            (["--resume"], "--resume: there is no checkpoint to resume")])
def test_bad_arguments_are_one_line(tmp_path, monkeypatch, capsys, args, expected):
    monkeypatch.setattr(sys, "argv", [str(SCRIPT), *args, "--out", str(tmp_path)])
    with pytest.raises(SystemExit) as stop:
        runpy.run_path(str(SCRIPT), run_name="__main__")
    assert stop.value.code == 2 and expected in capsys.readouterr().err
