"""``torchrl-hgat reproduce`` as a plan on torchrl_hgat.experiments: its runs, recipe and evaluation cases; on a tiny
budget every section of the report, a second call trains nothing, a later sitting continues the runs with the
epsilon schedule of their first, and ``--seconds`` budgets each run in training seconds."""
import json
from pathlib import Path

import pytest
import torch

from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError
from torchrl_hgat.experiments import Case, Run
from torchrl_hgat.reproduce import claims, eval_cases, plan, recipe

TINY = ["env.num_envs=4", "env.n_pois=6", "env.area_size=40", "env.episode_length=10", "model.hidden=16",
        "training.frames_per_batch=40", "training.warmup_frames=40", "training.updates_per_batch=1",
        "training.batch_size=16", "training.checkpoint_every=0"]


def test_plan_trains_baselines_at_each_n_and_hgat_at_20():
    names = {r.name for r in plan(3, 32000)}
    assert {f"uav_n20_hgat_vb_s{s}" for s in range(3)} <= names
    assert {f"uav_n{n}_{m}_s0" for n in (10, 30, 40) for m in ("dgn", "dqn", "hama", "maddpg", "hgat_vb")} <= names
    assert not any(name.startswith(("uav_n10_hgat_ac", "uav_n30_hgat_vb_no")) for name in names)
    assert {f"pp_{m}_s0" for m in ("hgat_vb", "hgat_ac", "dgn", "dqn", "hama", "maddpg")} <= names
    assert {"uav_n20_hgat_vb_no_h_s2", "uav_n20_hgat_vb_no_g_s0", "uav_n20_hgat_vb_no_c_s1", "drgn_n20_hgat_vb_s0"} <= names
    assert len(names) == 51


def test_the_runs_are_experiments_runs_with_the_recipe_and_their_evaluation_cases():
    runs = plan(2, 32000, only=["hgat_ac", "dqn", "hgat_vb_no_h"], extra=["model.hidden=64", "env.n_prey=3"])
    assert [r.name for r in runs] == [
        "uav_n20_hgat_ac_s0", "uav_n20_hgat_ac_s1", "pp_hgat_ac_s0", "uav_n20_dqn_s0", "uav_n20_dqn_s1",
        "uav_n10_dqn_s0", "uav_n30_dqn_s0", "uav_n40_dqn_s0", "pp_dqn_s0", "uav_n20_hgat_vb_no_h_s0",
        "uav_n20_hgat_vb_no_h_s1"]
    ac, no_h, pp = runs[1], runs[-1], runs[2]
    assert isinstance(ac, Run) and (ac.point, ac.seed, ac.method, ac.env, ac.n) == ("uav_n20_hgat_ac", 1, "hgat_ac",
                                                                                   "uav_recon", 20)
    recipe_ = ("model.hidden=128", "model.dtype=fp32", "env.num_envs=32", "training.frames_per_batch=3200",
               "training.warmup_frames=3200", "algo.eps_decay_frames=16000", "training.total_frames=32000",
               "training.eval_episodes=0", "training.checkpoint_every=10", "training.logger=none",
               "model.hidden=64")  # env.n_prey=3 applies to predator-prey only
    assert ac.overrides == ("env=uav_recon", "env.n_uavs=20", "algo=hgat_ac", *recipe_)
    assert no_h.overrides == ("env=uav_recon", "env.n_uavs=20", "algo=hgat_vb", "model.obs_hgat=false", *recipe_)
    assert pp.overrides == ("env=predator_prey", "algo=hgat_ac", *recipe_, "env.n_prey=3")
    out = Path("DIR")
    assert eval_cases(ac, out) == [
        Case(out / "runs" / "uav_n20_hgat_ac_s1" / "checkpoint.pt", eps,
             out / "evals" / f"uav_n20_hgat_ac_s1_at{n}_eps{e}.json", (f"env.n_uavs={n}",))
        for n in (10, 20, 30, 40) for eps, e in ((0.3, "0.3"), (0.0, "0"))]
    assert [c.path.name for c in eval_cases(runs[5], out)] == ["uav_n10_dqn_s0_at10_eps0.3.json",
                                                               "uav_n10_dqn_s0_at10_eps0.json"]
    assert eval_cases(pp, out) == []  # the cross-play plays those


@pytest.mark.parametrize("method, expected", [("hgat_vb", (3e-3, 128, 200, "auto")),
                                              ("hgat_vb_no_c", (3e-3, 128, 200, "auto")), ("dqn", (1e-3, 32, 5, "auto"))])
def test_every_method_trains_at_its_own_defaults(method, expected):
    from torchrl_hgat.config import parse_overrides

    cfg = parse_overrides(recipe(method, "uav_recon", 20, 0, 32000))
    assert (cfg.training.lr, cfg.training.updates_per_batch, cfg.algo.target_update_interval,
            cfg.model.frame) == expected


def test_seconds_add_a_time_limit_to_the_recipe_and_are_checked():
    assert recipe("dqn", "uav_recon", 20, 0, 32000, seconds=90)[9:12] == [
        "training.total_frames=32000", "training.time_limit_minutes=1.5", "training.seed=0"]
    assert not any("time_limit" in o for o in recipe("dqn", "uav_recon", 20, 0, 32000))
    with pytest.raises(ConfigError, match=r"^--seconds must be > 0, got 0$"):
        recipe("dqn", "uav_recon", 20, 0, 32000, seconds=0)
    with pytest.raises(ConfigError, match="--seconds sets training.time_limit_minutes: give one of them"):
        plan(1, 32000, extra=["training.time_limit_minutes=2"], seconds=60)


def test_reproduce_refuses_what_the_launcher_sets_and_seconds_beside_a_time_limit(capsys, tmp_path):
    assert cli_main(["reproduce", "--frames", "80", "--out", str(tmp_path / "a"), "--set", "training.seed=3"]) == 2
    assert "--set cannot set ['training.seed=3']: the launcher sets training.seed" in capsys.readouterr().err
    assert cli_main(["reproduce", "--frames", "80", "--out", str(tmp_path / "a"), "--seconds", "60", "--set",
                     "training.time_limit_minutes=1"]) == 2
    assert "--seconds sets training.time_limit_minutes" in capsys.readouterr().err
    assert not (tmp_path / "a").exists()


def _summary(out: Path, name: str) -> dict:
    return json.loads((out / "runs" / name / "summary.json").read_text())


def test_a_seconds_budget_over_two_sittings_keeps_the_first_epsilon_schedule(tmp_path, capsys):
    """One run (``--only hgat_vb_no_c --seeds 1``): 1 training second of at most 100,000 frames (epsilon over
    50,000), then a sitting of 120,000 frames and 2 seconds continues it with its first schedule, evaluations
    redone."""
    torch.set_num_threads(1)
    out, name = tmp_path / "rep", "uav_n20_hgat_vb_no_c_s0"
    argv = ["reproduce", "--frames", "100000", "--seconds", "1", "--seeds", "1", "--out", str(out), "--episodes", "2",
            "--workers", "0", "--only", "hgat_vb_no_c", "--bound", "", "--set", *TINY]
    assert cli_main(argv) == 0
    assert "training 1 of 1 runs (0 resumed)" in capsys.readouterr().out
    first = _summary(out, name)
    assert first["config"]["training"]["time_limit_minutes"] == 1 / 60
    assert first["time_limit_reached"] and first["config"]["algo"]["eps_decay_frames"] == 50000
    report = json.loads((out / "report.json").read_text())
    assert (report["frames"], report["seconds"], report["failed"]) == (100000, 1.0, {})
    assert (out / "REPORT.md").read_text().startswith(
        "# Reproduction report: 1 training seconds per run (at most 100,000 frames), seeds 0..0 at N = 20")
    evals = sorted(p.name for p in (out / "evals").glob("*.json"))
    assert evals == [f"{name}_at20_eps0.3.json", f"{name}_at20_eps0.json"]
    stamp = (out / "runs" / name / "checkpoint.pt").stat().st_mtime_ns
    assert cli_main(argv) == 0  # its seconds spent: finished, nothing trained or evaluated
    again = capsys.readouterr().out
    assert "training 0 of 1 runs" in again and "evaluating 0 of 2 run/N/epsilon cases" in again
    assert (out / "runs" / name / "checkpoint.pt").stat().st_mtime_ns == stamp
    argv[argv.index("--frames") + 1], argv[argv.index("--seconds") + 1] = "120000", "2"
    assert cli_main(argv) == 0
    printed = capsys.readouterr().out
    assert "training 1 of 1 runs (1 resumed)" in printed and "evaluating 2 of 2 run/N/epsilon cases" in printed
    second = _summary(out, name)
    assert second["config"]["algo"]["eps_decay_frames"] == 50000  # planned now: 60,000; kept from the first sitting
    assert second["config"]["training"]["total_frames"] == 120000
    assert second["config"]["training"]["time_limit_minutes"] == 2 / 60
    assert second["counters"]["frames"] > first["counters"]["frames"]
    recipe_line = (out / "REPORT.md").read_text().split("keeps the epsilon schedule of its first): `")[1]
    assert "algo.eps_decay_frames=50000 training.total_frames=120000 training.time_limit_minutes=0.03333333333333333 " \
           "training.seed=SEED" in recipe_line


@pytest.mark.slow
def test_reproduce_writes_every_section_and_reuses_finished_runs(tmp_path, capsys):
    torch.set_num_threads(1)
    bound = tmp_path / "bound.md"
    bound.write_text("| N | setting | coverage |\n|---|---|---|\n| 20 | uniform 10 5 | 0.306 |\n")
    argv = ["reproduce", "--frames", "80", "--seeds", "2", "--out", str(tmp_path / "rep"), "--episodes", "2",
            "--workers", "0", "--only", "hgat_vb", "dqn", "hgat_vb_no_c", "--bound", str(bound), "--set", *TINY]
    assert cli_main(argv) == 0
    report = (tmp_path / "rep" / "REPORT.md").read_text()
    assert "## Failed" not in report
    for section in ("## The paper's claims", "## Figure 5", "## Figure 6", "## Table A1", "## Table 3", "omniscient",
                    "## Replay memory", "## Runs", "| DQN | 30 |", "| without C |", "uav_recon_drgn", "(0.591)"):
        assert section in report, section
    for png in ("fig5.png", "fig6.png", "tournament.png"):
        assert (tmp_path / "rep" / png).stat().st_size > 10_000
    first = capsys.readouterr().out
    assert "training 16 of 16 runs" in first
    stamps = {p: p.stat().st_mtime for p in (tmp_path / "rep").rglob("*.pt")}
    assert cli_main(argv) == 0
    again = capsys.readouterr().out
    assert "training 0 of 16 runs" in again and "evaluating 0 of 40 run/N/epsilon cases" in again
    assert stamps == {p: p.stat().st_mtime for p in (tmp_path / "rep").rglob("*.pt")}
    # a later sitting with more frames continues the runs and refreshes their evaluations
    argv[argv.index("--frames") + 1] = "120"
    stale = tmp_path / "rep" / "evals" / "uav_n20_dqn_s0_at20_eps0.3.json"
    before = stale.read_text()
    assert cli_main(argv) == 0
    assert "training 16 of 16 runs (16 resumed)" in capsys.readouterr().out
    assert stale.read_text() != before
    summary = (tmp_path / "rep" / "runs" / "uav_n20_dqn_s0" / "summary.json").read_text()
    assert '"frames": 120' in summary


def test_reproduce_refuses_unknown_methods(capsys, tmp_path):
    assert cli_main(["reproduce", "--frames", "80", "--out", str(tmp_path), "--only", "qmix"]) == 2
    assert "--only takes methods of" in capsys.readouterr().err


def _entry(coverage, fairness, energy=0.7, std=0.01):
    return {m: {"mean": v, "std": std, "seeds": 3, "episodes": 10}
            for m, v in (("coverage", coverage), ("fairness", fairness), ("energy", energy))}


def test_claims_name_each_target_met_or_missed():
    table = {"hgat_vb|uav_recon|20|20|0.3": _entry(0.30, 0.60),
             "dgn|uav_recon|20|20|0.3": _entry(0.20, 0.50),
             "hama|uav_recon|20|20|0.3": _entry(0.15, 0.59),  # fairness within the spread: not clear
             "hgat_vb_no_c|uav_recon|20|20|0.3": _entry(0.25, 0.5),
             "hgat_vb_no_g|uav_recon|20|20|0.3": _entry(0.26, 0.5),  # above "without C": the order breaks
             "hgat_vb_no_h|uav_recon|20|20|0.3": _entry(0.10, 0.5),
             "hgat_vb|uav_recon_drgn|20|20|0.3": _entry(0.47, 0.79, energy=0.66)}
    score = lambda v: {"mean": v, "std": 0.1, "n": 10}  # noqa: E731
    tournament = {"scores": {"hgat_vb": {"hgat_vb": score(0.3), "dgn": score(0.5)},
                             "dgn": {"hgat_vb": score(0.1), "dgn": score(0.6)}}}
    lines = claims(table, tournament)
    assert lines[0].endswith("DGN 0.200 ± 0.010, HAMA 0.150 ± 0.010: **met**.")
    assert "HAMA 0.590 ± 0.010 (not clear): **missed**." in lines[1]
    assert lines[2].endswith("HGAT-VB 0.300 ± 0.010 > without C 0.250 ± 0.010 ≤ without G 0.260 ± 0.010 > "
                             "without H 0.100 ± 0.010: **missed**.")
    assert lines[3].endswith("behind on 1 of 2: DGN prey (DGN predators 0.600 > 0.500): **missed**.")
    assert lines[4].endswith("against every predator: **met**.")
    assert lines[5].endswith("C 0.470, F 0.790, E 0.660: **met**.")
    assert claims({}, None) == ["- HGAT-VB above every baseline at N = 20: **not run**.",
                                "- The ablation's order on coverage: **not run**.", "- The cross-play claims: **not run**.",
                                "- HGAT-VB in the named setting reaches Table A1: **not run**."]
