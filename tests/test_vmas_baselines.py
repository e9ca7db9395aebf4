"""benchmarks/vmas_baselines.py: the table and the issue's targets on hand-set evaluations, the fixed good-agent
policy of simple_tag on hand-set states, and its simple_tag recipe (``training.fixed_groups``: networks for the
adversaries only)."""
import importlib.util
import math
import sys
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("vmas_baselines", ROOT / "benchmarks" / "vmas_baselines.py")
vb = sys.modules["vmas_baselines"] = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(vb)


def _eval(ret_key, ret, **metrics):
    out = {ret_key: {"mean": ret, "std": 0.5, "n": 64}}
    out.update({k: {"mean": v, "std": 0.1, "n": 64} for k, v in metrics.items()})
    return {"metrics": out}


def _evals():
    e = {}
    for s, (r, r2) in enumerate([(1.0, 1.6), (2.0, 1.6), (3.0, 1.6)]):
        e[("discovery", "hgat_vb", s, 5)] = _eval("agent_return", r, covered=0.5)
        e[("discovery", "hgat_vb", s, 10)] = _eval("agent_return", r2, covered=0.7)
        e[("discovery", "mappo", s, 5)] = _eval("agent_return", 2.5 + 0.5 * s, covered=0.6)
        e[("discovery", "mappo", s, 10)] = {"cannot_run": "the value of shape torch.Size([128, 16]) does not fit. x"}
    e[("uav_recon", "hgat_vb", 0, 20)] = _eval("uav_return", 1.0, coverage=0.3, fairness=0.6, energy=0.7)
    e[("uav_recon", "hgat_vb", 0, 40)] = _eval("uav_return", 0.5, coverage=0.4, fairness=0.6, energy=0.7)
    e[("uav_recon", "iql", 0, 20)] = _eval("uav_return", 2.0, coverage=0.2, fairness=0.5, energy=0.6)
    return e


def test_table_and_targets_on_hand_set_evaluations():
    table = vb.aggregate(_evals())
    hg = table["discovery"]["hgat_vb"]
    assert hg["at_n"]["return"]["mean"] == pytest.approx(2.0)
    assert hg["at_n"]["return"]["std"] == pytest.approx(1.0)  # sample std over the 3 seeds' means
    assert hg["at_n"]["return"]["ci95"] == pytest.approx(4.303 / math.sqrt(3))
    assert hg["at_2n"]["covered"]["mean"] == pytest.approx(0.7) and hg["seeds"] == [0, 1, 2]
    assert table["discovery"]["mappo"]["at_2n"] is None and "does not fit" in table["discovery"]["mappo"]["cannot_run"]
    one = table["uav_recon"]["iql"]["at_n"]["return"]  # one seed: normal interval over its 64 episodes
    assert one["std"] == 0.5 and one["ci95"] == pytest.approx(1.96 * 0.5 / 8)

    goals = vb.targets(table)
    assert goals["uav_recon_hgat_best"]["met"] is False
    assert goals["uav_recon_hgat_best"]["best_by_return"] == "iql"
    assert goals["uav_recon_hgat_best"]["best_by_coverage"] == "hgat_vb"
    d = goals["discovery_within_ci"]  # MAPPO 3.0 ± 4.303 * 0.5 / sqrt(3): HGAT-VB's 2.0 is inside
    assert d["met"] is True and d["baseline"] == "mappo"
    assert d["baseline_ci95"][0] == pytest.approx(3.0 - 4.303 * 0.5 / math.sqrt(3))
    cases = goals["hgat_transfer_80"]["cases"]
    assert cases["discovery|hgat_vb"]["ratio"] == pytest.approx(0.8) and cases["discovery|hgat_vb"]["met"] is True
    assert cases["uav_recon|hgat_vb"]["ratio"] == pytest.approx(0.5) and cases["uav_recon|hgat_vb"]["met"] is False
    assert goals["hgat_transfer_80"]["met"] is False

    meta = {"frames": 640, "seeds": 3, "episodes": 64, "epsilon": 0.0, "command": "CMD",
            "machine": {"cores": 2, "cpu": "cpu"}, "wall_clock_hours": 0.5}
    md = vb.markdown(table, goals, meta, {("discovery", "mappo"): 12.4})
    assert "| HGAT-VB | 2.000 ± 1.000 | 0.500 ± 0.000 | 1.600 ± 0.000 | 0.80 | 0.700 ± 0.000 | – |" in md
    assert "| MAPPO | 3.000 ± 0.500 | 0.600 ± 0.000 | cannot run | – | cannot run | 12 |" in md
    assert "Cannot run at 2N (MAPPO)" in md and "torch.Size([128, 16])" in md
    assert "HGAT the best on UAV recon (return): **not met**" in md
    assert "best baseline's 95% CI or better: met" in md


def test_the_good_agent_flees_its_nearest_adversary_and_the_walls():
    from torchrl_hgat.heuristics import FleeNearestAdversary

    policy = FleeNearestAdversary()
    state = lambda *xy: torch.tensor([[[x, y, 0.0, 0.0] for x, y in xy]])  # noqa: E731
    td = TensorDict({"agent": {"state": state((0.0, 0.0), (0.0, 0.0), (0.95, 0.0))},
                     "adversary": {"state": state((0.1, 0.0), (0.0, -0.5), (0.5, 0.05))}}, batch_size=[1])
    # agents 0 and 1 at the origin: nearest adversary (0.1, 0) -> -x (action 1); agent 2 at x = 0.95: away from
    # (0.5, 0.05) is +x, outweighed by the wall push -(0.95 - 0.8) / 0.2 * 2 = -1.5 -> -x
    assert policy(td)["agent", "action"].tolist() == [[1, 1, 1]]
    td["adversary", "state"] = state((0.0, 0.2), (0.9, 0.9), (0.9, 0.9))
    td["agent", "state"] = state((0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert policy(td)["agent", "action"].tolist() == [[3, 3, 3]]  # away from (0, 0.2): -y


def test_simple_tag_runs_learn_for_the_adversaries_only_and_the_good_agent_flees(tmp_path):
    pytest.importorskip("vmas", reason="simple_tag needs vmas")
    from torchrl_hgat.algorithms import ALGORITHMS
    from torchrl_hgat.config import parse_overrides
    from torchrl_hgat.heuristics import FleeNearestAdversary
    from torchrl_hgat.train import check_config

    assert {vb.Run("simple_tag", m, 0).algo for m in vb.METHODS} <= set(ALGORITHMS)
    argv = vb.recipe(vb.Run("simple_tag", "iql", 0), 3200, tmp_path)
    assert "training.fixed_groups=agent=flee_nearest_adversary" in argv
    cfg = parse_overrides([*argv, "model.hidden=16"])
    algo = check_config(cfg)
    nets = algo.build_networks(cfg.env.make(num_envs=1, seed=0))
    assert list(nets) == ["adversary"]
    env = algo.make_env(nets, num_envs=2, seed=0)
    td = algo.with_fixed(algo.policy(nets, 0.0))(env.reset())
    assert td["adversary", "action"].shape == (2, 3)
    assert torch.equal(td["agent", "action"], FleeNearestAdversary()(td.clone())["agent", "action"])


def test_hgat_mappo_runs_as_mappo_with_the_hgat_model_on_every_task(tmp_path):
    from torchrl_hgat.config import parse_overrides

    for task in ("discovery", "simple_tag", "uav_recon"):
        argv = vb.recipe(vb.Run(task, "hgat_mappo", 0), 3200, tmp_path)
        assert "algo=mappo" in argv and "model=hgat" in argv
        cfg = parse_overrides(argv)
        assert (cfg.algo.name, cfg.model.name) == ("mappo", "hgat")
        fixed = "agent=flee_nearest_adversary" if task == "simple_tag" else ""
        assert cfg.training.fixed_groups == fixed
    assert "model=hgat" not in vb.recipe(vb.Run("discovery", "mappo", 0), 3200, tmp_path)
