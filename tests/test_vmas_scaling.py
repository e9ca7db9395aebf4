"""benchmarks/vmas_scaling.py on a tiny world: it records the raw VMAS step, its pairwise collision checks and
the wrapped step's parts."""
import json
import sys
from pathlib import Path

import pytest

pytest.importorskip("vmas")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import vmas_scaling  # noqa: E402


def test_overrides_keep_vmas_density():
    assert vmas_scaling.overrides(20)[2:6] == ["env.n_agents=20", "env.n_targets=28", "env.num_envs=1",
                                               "env.kwargs=x_semidim=2.0000,y_semidim=2.0000"]


def test_a_tiny_run_writes_its_rows(tmp_path):
    assert vmas_scaling.main(["--sizes", "3", "--steps", "1", "--out", str(tmp_path / "v")]) == 0
    (row,) = json.loads((tmp_path / "v.json").read_text())["rows"]
    assert row["n_agents"] == 3 and row["n_targets"] == 4 and row["collides_calls_per_step"] > 0
    assert row["raw_step_ms"] > 0 and row["policy_forward_ms"] > 0 and row["masks"] == "dense"
