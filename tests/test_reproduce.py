"""``torchrl-hgat reproduce`` on a tiny budget: every section of the report, and a second call trains nothing."""
import pytest
import torch

from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.reproduce import claims, plan

TINY = ["env.num_envs=4", "env.n_pois=6", "env.area_size=40", "env.episode_length=10", "model.hidden=16",
        "training.frames_per_batch=40", "training.warmup_frames=40", "training.updates_per_batch=1",
        "training.batch_size=16", "training.checkpoint_every=0"]


def test_plan_trains_baselines_at_each_n_and_hgat_at_20():
    names = {r.name for r in plan(3)}
    assert {f"uav_n20_hgat_vb_s{s}" for s in range(3)} <= names
    assert {f"uav_n{n}_{m}_s0" for n in (10, 30, 40) for m in ("dgn", "dqn", "hama", "maddpg", "hgat_vb")} <= names
    assert not any(name.startswith(("uav_n10_hgat_ac", "uav_n30_hgat_vb_no")) for name in names)
    assert {f"pp_{m}_s0" for m in ("hgat_vb", "hgat_ac", "dgn", "dqn", "hama", "maddpg")} <= names
    assert {"uav_n20_hgat_vb_no_h_s2", "uav_n20_hgat_vb_no_g_s0", "uav_n20_hgat_vb_no_c_s1", "drgn_n20_hgat_vb_s0"} <= names


@pytest.mark.slow
def test_reproduce_writes_every_section_and_reuses_finished_runs(tmp_path, capsys):
    torch.set_num_threads(1)
    bound = tmp_path / "bound.md"
    bound.write_text("| N | setting | coverage |\n|---|---|---|\n| 20 | uniform 10 5 | 0.306 |\n")
    argv = ["reproduce", "--frames", "80", "--seeds", "2", "--out", str(tmp_path / "rep"), "--episodes", "2",
            "--workers", "0", "--only", "hgat_vb", "dqn", "hgat_vb_no_c", "--bound", str(bound), "--set", *TINY]
    assert cli_main(argv) == 0
    report = (tmp_path / "rep" / "REPORT.md").read_text()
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
    assert "training 0 of 16 runs" in again and "evaluating 0 " in again
    assert stamps == {p: p.stat().st_mtime for p in (tmp_path / "rep").rglob("*.pt")}
    # a later sitting with more frames continues the runs and refreshes their evaluations
    argv[argv.index("--frames") + 1] = "120"
    stale = tmp_path / "rep" / "evals" / "uav_n20_dqn_s0_at20_eps0.3.json"
    before = stale.read_text()
    assert cli_main(argv) == 0
    assert "training 16 of 16 runs" in capsys.readouterr().out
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
