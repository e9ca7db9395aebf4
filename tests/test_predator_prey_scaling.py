"""benchmarks/predator_prey_scaling.py: the worlds at constant density, the episode counts, the report."""
import pytest

from benchmarks import predator_prey_scaling as pps
from torchrl_hgat.config import parse_overrides


@pytest.mark.parametrize("n, area, masks", [(5, 100.0, "dense"), (100, 447.2, "dense"), (1000, 1414.2, "none")])
def test_worlds_keep_the_paper_density_and_drop_the_masks_when_large(n, area, masks):
    env = parse_overrides(["env=predator_prey", *pps.world(n)]).env
    assert (env.n_predators, env.n_prey, env.area_size) == (n, n, area)
    assert env.n_predators / env.area_size ** 2 == pytest.approx(5 / 100.0 ** 2, rel=1e-3)
    assert env.make(num_envs=1).masks == masks


def test_fewer_episodes_in_larger_worlds():
    assert [pps.episodes_at(n, 64) for n in (5, 100, 1000)] == [64, 14, 5]
    assert pps.episodes_at(1000, 8) == 4  # at least 4


def test_markdown_lists_every_size_and_policy():
    score = {"mean": 0.5, "std": 0.1, "n": 4}
    cost = {"decision_us_per_agent": 12.0, "update_us_per_agent_sample": 34.0}
    result = {"threads": 1, "command": "python -m benchmarks.predator_prey_scaling", "checkpoints": {"vb": "vb.pt"},
              "sizes": [{"n": n, "episodes": 4, "masks": "dense", "score": {"vb": score, "heuristic": score},
                         "cost": {"vb": cost}} for n in (5, 100)]}
    lines = pps.markdown(result).splitlines()
    assert "| 5 | 4 | dense | 0.500 ± 0.100 | 0.500 ± 0.100 |" in lines
    assert "| 100 | 12.0 | 34.0 |" in lines
    assert not any("caught" in line for line in lines)  # a result of before the metric
    for row in result["sizes"]:
        row["caught"] = {"vb": {"mean": 0.75, "std": 0.25, "n": 4}, "heuristic": {"mean": 1.0, "std": 0.0, "n": 4}}
    lines = pps.markdown(result).splitlines()
    assert "| 100 | 0.750 ± 0.250 | 1.000 ± 0.000 |" in lines
