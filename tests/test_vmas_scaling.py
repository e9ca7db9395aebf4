"""benchmarks/vmas_scaling.py on a tiny world: it records VMAS's own step and its pairwise collision checks, the
wrapped step's parts in both pairwise modes and the per-agent update cost."""
import json

import pytest

from benchmarks.common import vmas_discovery_world

pytest.importorskip("vmas")
from benchmarks import vmas_scaling  # noqa: E402


def test_overrides_keep_vmas_density():
    assert vmas_discovery_world(20)[2:6] == ["env.n_agents=20", "env.n_targets=28", "env.num_envs=1",
                                               "env.kwargs=x_semidim=2.0000,y_semidim=2.0000"]


def test_a_tiny_run_writes_its_rows(tmp_path):
    assert vmas_scaling.main(["--sizes", "3", "4", "--steps", "1", "--vmas-max", "3", "--out", str(tmp_path / "v")]) == 0
    small, large = json.loads((tmp_path / "v.json").read_text())["rows"]
    assert small["n_agents"] == 3 and small["n_targets"] == 4 and small["collides_calls_per_step"] > 0
    assert [a["pairwise"] for a in small["acting"]] == ["vmas", "vectorised"]
    assert [a["pairwise"] for a in large["acting"]] == ["vectorised"] and "vmas_step_ms" not in large
    assert small["acting"][0]["masks"] == "dense" and small["update_us_per_agent_sample"] > 0
    assert (tmp_path / "v.md").read_text().count("| vectorised |") == 2
