"""benchmarks/training_throughput.py: its runner trains a tree with the overrides that tree knows and names the rest."""
import json
import os
import subprocess
import sys
from pathlib import Path

from benchmarks import training_throughput as tt

TINY = ["env.num_envs=4", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=80", "training.batch_size=16",
        "training.warmup_frames=80", "training.updates_per_batch=2", "training.total_frames=160",
        "training.checkpoint_every=0", "training.eval_episodes=0", "training.logger=none", "training.progress=false"]


def run(tmp_path: Path, extra: str) -> subprocess.CompletedProcess:
    """The runner on this tree: DQN at TINY and ``extra``, in ``tmp_path``."""
    argv = ["algo=dqn", *TINY, extra, f"training.out_dir={tmp_path / 'run'}"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": ""}
    return subprocess.run([sys.executable, "-c", tt.RUNNER, str(tt.ROOT), *argv], capture_output=True, text=True,
                          env=env, cwd=tmp_path)


def test_runner_drops_the_keys_the_tree_does_not_know_and_trains(tmp_path):
    proc = run(tmp_path, "model.no_such_option=1")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads((tmp_path / "dropped.json").read_text()) == ["model.no_such_option"]
    rows = [json.loads(line) for line in (tmp_path / "run" / "history.jsonl").read_text().splitlines()]
    assert [r["frames"] for r in rows] == [80, 160] and rows[-1]["updates"] == 4


def test_runner_still_fails_on_a_bad_value(tmp_path):
    proc = run(tmp_path, "model.hidden=-3")
    assert proc.returncode != 0 and "model.hidden" in proc.stderr
