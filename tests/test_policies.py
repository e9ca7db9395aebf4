"""The shipped policies (policies/): each loads and evaluates in its env, and the README's table names files that
exist, every one of them."""
import importlib.util
import re
from pathlib import Path

import pytest
import torch

from torchrl_hgat.checkpoint import load_checkpoint
from torchrl_hgat.evaluation import evaluate_checkpoint

POLICIES = Path(__file__).resolve().parents[1] / "policies"
FILES = sorted(POLICIES.glob("*.pt"))
#: the metric each env's evaluation reports, in [0, 1]
METRIC = {"uav_recon": "coverage", "uav_recon_drgn": "coverage", "predator_prey": "score", "vmas": "covered"}


def table_files() -> list[str]:
    """The files the first column of policies/README.md's table names."""
    text = (POLICIES / "README.md").read_text()
    return re.findall(r"^\| \[`([\w.-]+\.pt)`\]", text, flags=re.M)


def test_the_table_names_every_shipped_policy_and_only_those():
    assert sorted(table_files()) == [p.name for p in FILES]
    assert len(FILES) >= 4


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_a_shipped_policy_is_exported_small_and_without_training_state(path):
    state = load_checkpoint(path)
    assert {"config", "networks", "counters"} <= set(state)
    assert not {"optimizers", "optimizer", "losses", "rng", "logger"} & set(state)
    assert path.stat().st_size < 4 * 2 ** 20


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.name)
def test_a_shipped_policy_evaluates_in_its_env(path):
    env = load_checkpoint(path)["config"]["env"]["name"]
    if env == "vmas" and importlib.util.find_spec("vmas") is None:
        pytest.skip("needs the vmas extra")
    torch.set_num_threads(1)
    result = evaluate_checkpoint(path, episodes=2, epsilon=0.0, seed=1000, chunk=2)
    metric = result["metrics"][METRIC[env]]
    assert result["episodes"] == 2 and metric["n"] == 2
    assert 0.0 <= metric["mean"] <= 1.0
