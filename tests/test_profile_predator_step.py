"""benchmarks/profile_predator_step.py: the stages of one acting step on the dense and the sparse path."""
import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]
SPEC = importlib.util.spec_from_file_location("profile_predator_step", ROOT / "benchmarks" / "profile_predator_step.py")
pps = importlib.util.module_from_spec(SPEC)
SPEC.loader.exec_module(pps)
CHECKPOINT = ROOT / "policies/predator_prey_n5_predators.pt"


@pytest.mark.parametrize("edge_impl", ["auto", "gather"])
def test_stages_cover_the_step_and_the_sparse_path_counts_its_edges(edge_impl):
    dense, sparse = (pps.profile_size(str(CHECKPOINT), n, steps=2, edge_impl=edge_impl) for n in (5, 300))
    assert (dense["worlds"], dense["agents"], sparse["worlds"], sparse["agents"]) == (100, 1000, 1, 600)
    for row in (dense, sparse):
        stages = row["us_per_agent"]
        assert list(stages) == ["predator neighbours", *pps.MODULE_STAGES.values(), "predator rest",
                                "prey heuristic", "env step"]
        assert all(v >= 0 for k, v in stages.items() if k != "predator rest")
        assert row["total_us_per_agent"] == pytest.approx(sum(stages.values()))
        assert 0 < len(row["top_ops"]) <= 12
    assert dense["us_per_agent"]["predator neighbours"] == 0 and dense["edges_per_predator"] == {}
    assert sparse["us_per_agent"]["predator neighbours"] > 0
    edges = sparse["edges_per_predator"]
    assert set(edges) == {"predator/obs_mask/predator", "predator/obs_mask/prey", "predator/comm_mask/predator"}
    assert edges["predator/obs_mask/predator"] == 1.0  # itself only


def test_rounds_interleave_the_sizes_and_report_medians():
    result = pps.run(str(CHECKPOINT), [5, 300], steps=1, edge_impl="auto", repeats=3)
    assert [[row["n"] for row in r] for r in result["repeats"]] == [[5, 300]] * 3
    for i, row in enumerate(result["sizes"]):
        totals = sorted(r[i]["total_us_per_agent"] for r in result["repeats"])
        assert row["total_us_per_agent"] == totals[1]
        assert set(row["cost"]) == {"decision_us_per_agent", "update_us_per_agent_sample"}
    acting = [r[1]["cost"]["decision_us_per_agent"] / r[0]["cost"]["decision_us_per_agent"] for r in result["repeats"]]
    assert result["ratios"]["acting (predator_prey_scaling)"] == acting
    lines = pps.markdown({"threads": 1, "command": "c", **result,
                          "machine": {"lscpu_model": "cpu", "cpus": 2, "load_average": [0.5]}}).splitlines()
    assert sum(line.startswith("| predator ") for line in lines) == 6 and lines[-1].startswith("Predator forward's")
    assert sum(line.startswith("- ") for line in lines) == 3
