"""benchmarks/vmas_baselines.py: the table and the targets on hand-set evaluations, the fixed good-agent
policy of simple_tag on hand-set states, its simple_tag recipe (``training.fixed_groups``: networks for the
adversaries only), its runs and evaluation cases as torchrl_hgat.experiments plans them, and a tiny run trained
to a ``--seconds`` budget over sittings."""
import json
import math
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from benchmarks import vmas_baselines as vb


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


def test_a_random_row_beside_the_methods_and_not_in_the_targets():
    evals = _evals()
    evals[("discovery", "random", 0, 5)] = _eval("agent_return", 5.0, covered=0.9)  # above every method
    evals[("discovery", "random", 0, 10)] = _eval("agent_return", 4.0, covered=0.95)
    table = vb.aggregate(evals)
    assert list(table["discovery"]) == ["hgat_vb", "mappo", "random"]
    assert table["discovery"]["random"]["at_n"]["return"]["std"] == 0.5  # one "seed": the std over its episodes
    goals = vb.targets(table)
    assert goals == vb.targets(vb.aggregate(_evals()))  # random is no baseline of the targets
    meta = {"frames": 640, "seeds": 3, "episodes": 64, "epsilon": 0.0, "command": "CMD",
            "machine": {"cores": 2, "cpu": "cpu"}, "wall_clock_hours": 0.5}
    md = vb.markdown(table, goals, meta)
    assert "| random | 5.000 ± 0.500 | 0.900 ± 0.100 | 4.000 ± 0.500 | 0.80 | 0.950 ± 0.100 | – |" in md


TINY_UAV = ["env.n_pois=6", "env.episode_length=10"]


def test_the_random_row_is_the_evaluate_clis_random_baseline(tmp_path):
    """The same seeded episodes as ``torchrl-hgat evaluate --baseline random``, its metrics to the last bit, plus
    the group's return."""
    from torchrl_hgat.cli import main

    assert vb.random_overrides("uav_recon", 3, TINY_UAV) == ["env=uav_recon", "env.n_uavs=3", *TINY_UAV]
    assert vb.random_overrides("simple_tag", 3) == ["env=vmas", "env.scenario=simple_tag", "env.num_adversaries=3",
                                                    "training.fixed_groups=agent=flee_nearest_adversary"]
    ours = vb.evaluate_random("uav_recon", 3, 4, extra=TINY_UAV)
    assert main(["evaluate", "--baseline", "random", "--episodes", "4", "--out", str(tmp_path / "cli.json"),
                 *vb.random_overrides("uav_recon", 3, TINY_UAV)]) == 0
    cli = json.loads((tmp_path / "cli.json").read_text())["metrics"]
    assert {k: v for k, v in ours["metrics"].items() if k != "uav_return"} == cli
    assert set(ours["metrics"]["uav_return"]) == {"mean", "std", "n"} and ours["metrics"]["uav_return"]["n"] == 4

    vb.run_random(["uav_recon"], 4, tmp_path, TINY_UAV)
    saved = json.loads(vb.random_path("uav_recon", tmp_path, 20).read_text())  # the task's N (20), its 2N (40)
    assert saved["overrides"] == vb.random_overrides("uav_recon", 20, TINY_UAV) and saved["episodes"] == 4
    assert vb.random_path("uav_recon", tmp_path, 40).exists()
    mtime = vb.random_path("uav_recon", tmp_path, 20).stat().st_mtime_ns
    vb.run_random(["uav_recon"], 4, tmp_path, TINY_UAV)  # on disk with the same settings: kept
    assert vb.random_path("uav_recon", tmp_path, 20).stat().st_mtime_ns == mtime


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

    assert {run.algo for run in vb.plan(["simple_tag"], vb.METHODS, 1, 3200)} <= set(ALGORITHMS)
    argv = vb.recipe("simple_tag", "iql", 0, 3200)
    assert "training.fixed_groups=agent=flee_nearest_adversary" in argv
    cfg = parse_overrides([*argv, "model.hidden=16"])
    algo = check_config(cfg)
    nets = algo.build_networks(cfg.env.make(num_envs=1, seed=0))
    assert list(nets) == ["adversary"]
    env = algo.make_env(nets, num_envs=2, seed=0)
    td = algo.with_fixed(algo.policy(nets, 0.0))(env.reset())
    assert td["adversary", "action"].shape == (2, 3)
    assert torch.equal(td["agent", "action"], FleeNearestAdversary()(td.clone())["agent", "action"])


def test_hgat_mappo_runs_as_mappo_with_the_hgat_model_on_every_task():
    from torchrl_hgat.config import parse_overrides

    for task in ("discovery", "simple_tag", "uav_recon"):
        argv = vb.recipe(task, "hgat_mappo", 0, 3200)
        assert "algo=mappo" in argv and "model=hgat" in argv
        cfg = parse_overrides(argv)
        assert (cfg.algo.name, cfg.model.name) == ("mappo", "hgat")
        fixed = "agent=flee_nearest_adversary" if task == "simple_tag" else ""
        assert cfg.training.fixed_groups == fixed
    assert "model=hgat" not in vb.recipe("discovery", "mappo", 0, 3200)


@pytest.mark.parametrize("method", ["hgat_vb", "iql"])
def test_the_q_learning_methods_share_one_recipe(method):
    from torchrl_hgat.config import parse_overrides

    cfg = parse_overrides(vb.recipe("uav_recon", method, 0, 6400))
    assert (cfg.training.lr, cfg.training.updates_per_batch, cfg.algo.target_update_interval) == (1e-3, 32, 5)


def test_the_runs_are_experiments_runs_and_their_cases_are_at_n_and_2n():
    from torchrl_hgat.experiments import Case, Run

    runs = vb.plan(["discovery", "uav_recon"], ["hgat_mappo", "iql"], 2, 6400, extra=["env.n_pois=30"], seconds=90)
    assert [r.name for r in runs] == [f"{t}_{m}_s{s}" for t in ("discovery", "uav_recon") for m in ("hgat_mappo", "iql")
                                      for s in (0, 1)]
    run = runs[-1]
    assert isinstance(run, Run) and (run.point, run.seed, run.task, run.method, run.algo) == (
        "uav_recon_iql", 1, "uav_recon", "iql", "iql")
    assert run.overrides == (
        "env=uav_recon", "env.n_uavs=20", "algo=iql", "model.hidden=128", "model.dtype=fp32", "model.frame=absolute",
        "env.num_envs=32",
        "training.frames_per_batch=3200", "training.lr=1e-3", "training.updates_per_batch=32",
        "training.warmup_frames=3200", "algo.eps_decay_frames=3200", "training.total_frames=6400", "training.time_limit_minutes=1.5",
        "training.eval_episodes=0", "training.checkpoint_every=10", "training.logger=none", "env.n_pois=30")
    assert runs[0].overrides[:4] == ("env=vmas", "env.scenario=discovery", "env.n_agents=5", "algo=mappo")
    assert "env.n_pois=30" not in runs[0].overrides and "algo.eps_decay_frames=3200" not in runs[0].overrides  # PPO
    out = Path("DIR")
    assert vb.eval_cases(runs[0], out, 0.0) == [
        Case(out / "runs" / "discovery_hgat_mappo_s0" / "checkpoint.pt", 0.0,
             out / "evals" / f"discovery_hgat_mappo_s0_at{k}.json", (f"env.n_agents={k}",)) for k in (5, 10)]


TINY = ["env.num_envs=4", "env.n_pois=6", "env.area_size=40", "env.episode_length=10", "model.hidden=16",
        "training.frames_per_batch=40", "training.warmup_frames=40", "training.updates_per_batch=1",
        "training.batch_size=16", "training.checkpoint_every=0"]


def test_a_seconds_budget_over_sittings_trains_resumes_and_reevaluates(tmp_path, capsys):
    """IQL on UAV recon, 1 training second of at most 100,000 frames (epsilon over 50,000); a second call trains
    and evaluates nothing; 2 seconds of 120,000 frames continue the run with its first schedule."""
    torch.set_num_threads(1)
    out, name = tmp_path / "vmas", "uav_recon_iql_s0"
    argv = ["--frames", "100000", "--seconds", "1", "--seeds", "1", "--episodes", "2", "--workers", "0", "--out",
            str(out), "--tasks", "uav_recon", "--methods", "iql", "--set", *TINY]
    assert vb.main(argv) == 0
    printed = capsys.readouterr().out
    assert "training 1 of 1 runs (0 resumed)" in printed and "evaluating 2 of 2 run/N cases" in printed
    result = json.loads((out / "vmas_baselines.json").read_text())
    assert (result["frames"], result["seconds"], result["failed"]) == (100000, 1.0, {})
    assert list(result["evaluations"]) == ["uav_recon|iql|0|20", "uav_recon|iql|0|40", "uav_recon|random|0|20",
                                           "uav_recon|random|0|40"]
    assert "random baseline: uav_recon at N = 40" in printed and "uav_recon" in result["table"]
    assert set(result["table"]["uav_recon"]) == {"iql", "random"}
    assert "1 training seconds (at most 100,000 frames) per run" in (out / "vmas_baselines.md").read_text()
    summary = json.loads((out / "runs" / name / "summary.json").read_text())
    assert summary["time_limit_reached"] and summary["config"]["algo"]["eps_decay_frames"] == 50000
    assert result["runs"][name]["command"].endswith(f"training.checkpoint_every=0 training.out_dir={out / 'runs' / name}")
    # the grid's case at N equals what `_evaluate` (the subprocess of --workers >= 1) writes, timing aside
    at20 = json.loads((out / "evals" / f"{name}_at20.json").read_text())
    checkpoint = out / "runs" / name / "checkpoint.pt"
    assert vb.main(["_evaluate", "--checkpoint", str(checkpoint), "--episodes", "2", "--epsilon", "0.0", "--seed",
                    "1000", "--out", str(tmp_path / "sub.json"), "env.n_uavs=20"]) == 0
    sub = json.loads((tmp_path / "sub.json").read_text())
    assert {k: v for k, v in sub.items() if k != "seconds"} == {k: v for k, v in at20.items() if k != "seconds"}
    assert (at20["overrides"], at20["seed"], at20["checkpoint"]) == (["env.n_uavs=20"], 1000, str(checkpoint))
    assert vb.main(argv) == 0
    again = capsys.readouterr().out
    assert "training 0 of 1 runs" in again and "evaluating 0 of 2 run/N cases" in again
    assert "random baseline" not in again  # its evaluations are kept
    argv[1], argv[3] = "120000", "2"
    assert vb.main(argv) == 0
    printed = capsys.readouterr().out
    assert "training 1 of 1 runs (1 resumed)" in printed and "evaluating 2 of 2 run/N cases" in printed
    summary = json.loads((out / "runs" / name / "summary.json").read_text())
    assert summary["config"]["algo"]["eps_decay_frames"] == 50000  # planned now: 60,000; kept from the first sitting
    assert summary["config"]["training"]["time_limit_minutes"] == 2 / 60
    assert json.loads((out / "vmas_baselines.json").read_text())["seconds"] == 2.0
