"""``torchrl-hgat sweep`` on tiny runs: aggregated figures equal the runs' evaluations, a second call trains nothing,
an interrupted run resumes to its planned frames, bad input is refused before anything runs; the evaluation grid's
cases (env overrides, their own paths, a custom evaluator or command); a run resumed with ``keep`` fields."""
import contextlib
import io
import json
import shutil
import statistics

import pytest
import torch

from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.evaluation import evaluate_checkpoint as library_evaluate_checkpoint
from torchrl_hgat.experiments import Case, evaluate_cases, evaluate_checkpoint, run_state, sweep_plan, train_runs
from torchrl_hgat.experiments.launch import launch_config
from torchrl_hgat.plots import read_history
from torchrl_hgat.train import train

TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160", "training.updates_per_batch=2", "training.total_frames=320",
        "training.checkpoint_every=0", "training.eval_episodes=0", "training.logger=none"]
POINTS = ("model.hidden-16", "model.hidden-32")


def sweep_argv(out, *extra, set_=TINY):
    return ["sweep", "--grid", "model.hidden=16,32", "--seeds", "2", "--set", *[o for o in set_ if "hidden" not in o],
            "--episodes", "4", "--epsilons", "0.3", "0", "--workers", "0", "--out", str(out), *extra]


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """A 2-point x 2-seed sweep run in this process: its folder and what it printed."""
    torch.set_num_threads(1)
    out = tmp_path_factory.mktemp("sweep")
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert cli_main(sweep_argv(out)) == 0
    return out, printed.getvalue()


def test_sweep_aggregates_the_runs_evaluations_and_ranks_them(swept):
    out, printed = swept
    assert "training 4 of 4 runs (0 resumed)" in printed and "evaluating 8 of 8 run/epsilon cases" in printed
    result = json.loads((out / "sweep.json").read_text())
    assert [e["point"] for e in sorted(result["points"], key=lambda e: e["point"])] == list(POINTS)
    for entry in result["points"]:
        assert entry["runs"] == [f"{entry['point']}__seed-{s}" for s in (0, 1)]
        for eps in ("0.3", "0"):
            runs = [json.loads((out / "evals" / f"{name}_eps{eps}.json").read_text())["metrics"]
                    for name in entry["runs"]]
            assert set(entry["evaluations"][eps]) == {"coverage", "fairness", "energy"}
            for metric, agg in entry["evaluations"][eps].items():
                values = [r[metric]["mean"] for r in runs]
                assert agg["values"] == values and agg["seeds"] == [0, 1] and agg["episodes"] == 4
                assert agg["mean"] == pytest.approx(statistics.fmean(values), rel=1e-12, abs=1e-15)
                assert agg["std"] == pytest.approx(statistics.pstdev(values), rel=1e-12, abs=1e-15)
    coverage = [e["evaluations"]["0.3"]["coverage"]["mean"] for e in result["points"]]
    assert [e["rank"] for e in result["points"]] == [1, 2] and coverage == sorted(coverage, reverse=True)
    assert result["rank"] == {"metric": "coverage", "epsilon": 0.3, "ascending": False} and not result["failed"]
    table = (out / "sweep.md").read_text()
    assert "| 1 | `model.hidden=" in table and "## epsilon = 0" in table
    for png in ("curves_frames.png", "curves_seconds.png"):
        assert (out / png).stat().st_size > 10_000
    rows = read_history(out / "runs" / f"{POINTS[0]}__seed-0" / "history.jsonl")
    assert [r["frames"] for r in rows] == [160, 320]


def test_a_second_sweep_trains_nothing_and_a_changed_one_is_refused(swept, capsys):
    out, _ = swept
    files = sorted(p for p in (out / "runs").rglob("*") if p.is_file())
    before = {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in files}
    assert cli_main(sweep_argv(out)) == 0
    printed = capsys.readouterr().out
    assert "training 0 of 4 runs" in printed and "evaluating 0 of 8 run/epsilon cases" in printed
    assert before == {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in files}
    assert cli_main(sweep_argv(out, set_=[*TINY, "training.lr=0.01"])) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "holds a run trained with other settings: training.lr=0.01" in err, err
    assert before == {p: (p.read_bytes(), p.stat().st_mtime_ns) for p in files}


def test_a_sweep_continued_from_a_committed_folder_trains_only_the_named_points(swept, tmp_path, capsys, monkeypatch):
    out, _ = swept
    committed = tmp_path / "committed"  # what a results folder keeps: the evaluations and the histories
    shutil.copytree(out / "evals", committed / "evals", ignore=shutil.ignore_patterns("*.log"))
    for history in (out / "runs").glob("*/history.jsonl"):
        (committed / "runs" / history.parent.name).mkdir(parents=True)
        shutil.copy(history, committed / "runs" / history.parent.name)
    argv = ["sweep", "--grid", "model.hidden=16,32,24", *sweep_argv(committed)[3:]]
    assert cli_main([*argv, "--points", "model.hidden-64"]) == 2
    err = capsys.readouterr().err
    assert "--points must name points of the sweep, one of model.hidden-16, model.hidden-32, model.hidden-24" in err
    assert cli_main([*argv, "--points", "model.hidden-24"]) == 0
    printed = capsys.readouterr().out
    assert "training 2 of 2 runs (0 resumed)" in printed and "evaluating 4 of 4 run/epsilon cases" in printed
    before = {e["point"]: e for e in json.loads((out / "sweep.json").read_text())["points"]}
    after = {e["point"]: e for e in json.loads((committed / "sweep.json").read_text())["points"]}
    assert set(after) == {*POINTS, "model.hidden-24"} and all(e["rank"] for e in after.values())
    for point in POINTS:
        assert after[point]["evaluations"] == before[point]["evaluations"]
        last = [read_history(committed / "runs" / name / "history.jsonl")[-1] for name in after[point]["runs"]]
        assert after[point]["frames"] == 320 and before[point]["frames"] == 320
        assert after[point]["train_seconds"] == pytest.approx(statistics.fmean(r["seconds"] for r in last))
    assert not (committed / "runs" / f"{POINTS[0]}__seed-0" / "checkpoint.pt").exists()
    written = json.loads((committed / "sweep.json").read_text())
    assert written["commands"] == [written["command"]]  # the committed folder had no sweep.json
    monkeypatch.setattr("sys.argv", ["torchrl-hgat", *argv, "--points", "model.hidden-24"])  # the recorded command
    assert cli_main([*argv, "--points", "model.hidden-24"]) == 0  # trains nothing: a second command
    assert cli_main([*argv, "--points", "model.hidden-24"]) == 0  # the same again: recorded once
    capsys.readouterr()
    again = json.loads((committed / "sweep.json").read_text())
    assert len(again["commands"]) == 2 and again["commands"][0] == written["command"]
    assert again["commands"][1] == again["command"] and again["command"].endswith("--points model.hidden-24")
    md = (committed / "sweep.md").read_text()
    assert "Commands, in order" in md and f"1. `{written['command']}`" in md and f"2. `{again['command']}`" in md


@pytest.mark.slow
def test_an_interrupted_run_resumes_to_the_planned_frames_in_a_subprocess(tmp_path, capsys):
    torch.set_num_threads(1)
    full = [o for o in TINY if "total_frames" not in o] + ["training.total_frames=640"]
    runs, configs = sweep_plan([], full, 1)
    (run,) = runs
    folder = run.folder(tmp_path)
    train(parse_overrides([*run.train_overrides(tmp_path), "training.total_frames=320"]))
    (folder / "summary.json").unlink()  # killed after its last checkpoint: a checkpoint, no summary
    half = read_history(folder / "history.jsonl")
    assert run_state(run, launch_config(run, configs[run.point], tmp_path), tmp_path) == ("resume", 320)
    argv = ["sweep", "--seeds", "1", "--set", *full, "--episodes", "4", "--epsilons", "0", "--workers", "1",
            "--out", str(tmp_path)]
    assert cli_main(argv) == 0
    printed = capsys.readouterr().out
    assert "training 1 of 1 runs (1 resumed)" in printed and "(resumed at 320 of 640 frames)" in printed
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["counters"]["frames"] == 640 and summary["config"]["training"]["resume"].endswith("checkpoint.pt")
    rows = read_history(folder / "history.jsonl")
    assert rows[:2] == half and [r["frames"] for r in rows] == [160, 320, 480, 640]
    # the subprocess's `torchrl-hgat evaluate` gives what the in-process evaluation (--workers 0) gives
    written = json.loads((tmp_path / "evals" / "base__seed-0_eps0.json").read_text())
    assert written["metrics"] == evaluate_checkpoint(folder / "checkpoint.pt", 4, 0.0, 1000)["metrics"]


@pytest.mark.parametrize("grid, sets, other, expected", [
    (["training.lrr=1e-3,3e-4"], [], [], "--grid training.lrr=1e-3: unknown config key 'training.lrr'"),
    (["training.lr=1e-3,abc"], [], [], "--grid training.lr=abc: training.lr must be a float, got 'abc'"),
    (["training.lr"], [], [], "--grid takes KEY=VALUE1,VALUE2,... items, got 'training.lr'"),
    (["env.num_envs=8,7"], [], [], "--grid point env.num_envs=7: training.frames_per_batch (160) must be a multiple"),
    (["model.hidden=16"], ["model.hidden=32"], [], "--grid and --set both set ['model.hidden']"),
    ([], ["model.hiden=3"], [], "--set: unknown config key 'model.hiden'"),
    ([], ["env.num_envs=0"], [], "--set: env.num_envs must be >= 1, got 0"),
    ([], ["training.seed=3"], [], "--set cannot set ['training.seed=3']: the launcher sets training.seed"),
    ([], [], ["--rank", "coverag"], "--rank must be an evaluation metric of every point, one of ('coverage', "
                                    "'fairness', 'energy'), got 'coverag'"),
    ([], [], ["--epsilons", "0.3", "2"], "--epsilons must be distinct values in [0, 1], got [0.3, 2.0]"),
])
def test_bad_grid_and_set_items_are_refused_before_anything_runs(capsys, tmp_path, grid, sets, other, expected):
    out = tmp_path / "never"
    keys = {o.partition("=")[0] for o in grid + sets}  # each key once
    tiny = [o for o in TINY if o.partition("=")[0] not in keys]
    assert cli_main(["sweep", "--grid", *grid, "--set", *tiny, *sets, "--out", str(out), "--workers", "0", *other]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("torchrl-hgat: error:") and expected in err, err
    assert not out.exists()


def test_one_at_a_time_plans_the_base_and_one_point_per_value():
    runs, configs = sweep_plan(["model.heads=2,8", "training.lr=3e-4"], TINY, 2, one_at_a_time=True)
    assert list(configs) == ["base", "model.heads-2", "model.heads-8", "training.lr-3e-4"]
    assert [r.name for r in runs[:2]] == ["base__seed-0", "base__seed-1"] and len(runs) == 8
    base, lr = configs["base"], configs["training.lr-3e-4"]
    assert (lr.training.lr, lr.model.heads) == (3e-4, base.model.heads)
    assert (configs["model.heads-8"].model.heads, configs["model.heads-8"].training.lr) == (8, base.training.lr)
    assert [r.overrides for r in runs if r.point == "base"] == [tuple(TINY)] * 2


def test_a_seconds_budget_stops_each_run_by_training_time_and_a_second_call_trains_nothing(tmp_path, capsys):
    torch.set_num_threads(1)
    capped = [o for o in TINY if "total_frames" not in o and "hidden" not in o] + ["training.total_frames=160000"]
    argv = ["sweep", "--grid", "model.hidden=16", "--seeds", "1", "--seconds", "1.5", "--set", *capped,
            "--episodes", "2", "--epsilons", "0", "--workers", "0", "--out", str(tmp_path)]
    assert cli_main(argv) == 0
    summary = json.loads((tmp_path / "runs" / "model.hidden-16__seed-0" / "summary.json").read_text())
    assert summary["time_limit_reached"] and summary["config"]["training"]["time_limit_minutes"] == 1.5 / 60
    assert 1.5 <= summary["counters"]["train_seconds"] and summary["counters"]["frames"] < 160000
    capsys.readouterr()
    assert cli_main(argv) == 0
    assert "training 0 of 1 runs" in capsys.readouterr().out
    assert cli_main([*argv, "--set", "training.time_limit_minutes=1"]) == 2
    assert "--seconds sets training.time_limit_minutes" in capsys.readouterr().err


def test_grid_cases_carry_env_overrides_their_own_paths_and_a_custom_evaluator(swept, tmp_path, capsys):
    out, _ = swept
    checkpoint = out / "runs" / f"{POINTS[0]}__seed-0" / "checkpoint.pt"
    at5, at3 = tmp_path / "evals" / "r_at5.json", tmp_path / "evals" / "r_at3.json"
    cases = [Case(checkpoint, 0.0, at5, ("env.n_uavs=5",)), Case(checkpoint, 0.3, at3)]
    assert evaluate_cases(cases, 2, 1000, workers=0, what="run/N") == {}
    assert "evaluating 2 of 2 run/N cases (2 episodes each)" in capsys.readouterr().out
    written = json.loads(at5.read_text())
    assert written["env"]["n_uavs"] == 5 and json.loads(at3.read_text())["env"]["n_uavs"] == 3
    assert written["metrics"] == library_evaluate_checkpoint(checkpoint, 2, 0.0, 1000,
                                                             env_overrides=["env.n_uavs=5"])["metrics"]
    assert written["command"] == (f"torchrl-hgat evaluate --checkpoint {checkpoint} --episodes 2 --epsilon 0.0 --seed "
                                  "1000 --out OUT env.n_uavs=5")
    calls = []

    def evaluator(checkpoint, episodes, epsilon, seed, env_overrides):
        calls.append((checkpoint, episodes, epsilon, seed, env_overrides))
        return {"metrics": {"x": {"mean": epsilon, "std": 0.0, "n": episodes}}}

    mine = tmp_path / "mine.json"
    cases.append(Case(checkpoint, 0.5, mine, ("env.n_uavs=4",)))
    assert evaluate_cases(cases, 3, 7, workers=0, evaluator=evaluator) == {}  # only the case without its JSON
    assert calls == [(checkpoint, 3, 0.5, 7, ("env.n_uavs=4",))]
    assert json.loads(mine.read_text()) == {"metrics": {"x": {"mean": 0.5, "std": 0.0, "n": 3}}}
    missing = Case(tmp_path / "none.pt", 0.0, tmp_path / "none.json")
    assert evaluate_cases([missing], 2, 1000, workers=0, evaluator=evaluator) == {
        "none": f"no checkpoint {tmp_path / 'none.pt'}"}
    assert len(calls) == 1 and not missing.path.exists()


def test_grid_cases_run_their_command_in_a_subprocess_with_the_evaluate_arguments(tmp_path):
    """``workers >= 1``: ``python COMMAND --checkpoint C --episodes K --epsilon E --seed S --out PATH [ENV]``, one
    thread, the package's tree first on the path; here a command that writes what it got."""
    import os
    from pathlib import Path

    checkpoint = tmp_path / "checkpoint.pt"
    checkpoint.write_bytes(b"")
    echo = ("import json, os, sys; out = sys.argv[sys.argv.index('--out') + 1]; json.dump({'argv': sys.argv[1:], "
            "'threads': os.environ['OMP_NUM_THREADS'], 'path': os.environ['PYTHONPATH'].split(os.pathsep)[0]}, "
            "open(out, 'w'))")
    cases = [Case(checkpoint, 0.3, tmp_path / "a.json", ("env.n_uavs=40",)), Case(checkpoint, 0.0, tmp_path / "b.json")]
    assert evaluate_cases(cases, 5, 11, workers=2, command=("-c", echo)) == {}
    root = str(Path(__file__).resolve().parents[1])
    assert json.loads(cases[0].path.read_text()) == {
        "argv": ["--checkpoint", str(checkpoint), "--episodes", "5", "--epsilon", "0.3", "--seed", "11", "--out",
                 str(cases[0].path), "env.n_uavs=40"], "threads": "1", "path": root}
    assert json.loads(cases[1].path.read_text())["argv"][-2:] == ["--out", str(cases[1].path)]
    failing = Case(checkpoint, 0.0, tmp_path / "c.json")
    assert evaluate_cases([failing], 5, 11, workers=1, command=("-c", "raise SystemExit(3)")) == {
        "c": f"exit code 3; see {tmp_path / 'c.log'}"}
    assert os.path.exists(tmp_path / "c.log")


def test_a_resumed_run_keeps_the_keep_fields_of_its_first_sitting(tmp_path, capsys):
    """A schedule that follows the budget (``algo.eps_decay_frames`` = half the frames) changes with it; a run
    resumed with ``keep=("algo.eps_decay_frames",)`` continues its checkpoint's, without it the folder is refused
    (``training.total_frames`` may change either way: ``train.RESUMABLE``)."""
    torch.set_num_threads(1)
    base = [o for o in TINY if "total_frames" not in o]

    def planned(frames: int):
        runs, configs = sweep_plan([], [*base, f"training.total_frames={frames}",
                                        f"algo.eps_decay_frames={frames // 2}"], 1)
        return runs, configs, launch_config(runs[0], configs[runs[0].point], tmp_path)

    runs, configs, _ = planned(160)
    assert train_runs(runs, configs, tmp_path, 0) == {}
    runs, configs, cfg = planned(320)
    with pytest.raises(ConfigError, match=r"holds a run trained with other settings: algo.eps_decay_frames=160 "
                                          r"\(trained: 80\); give another --out"):
        run_state(runs[0], cfg, tmp_path)
    keep = ("algo.eps_decay_frames",)
    assert run_state(runs[0], cfg, tmp_path, keep) == ("resume", 160)
    capsys.readouterr()
    assert train_runs(runs, configs, tmp_path, 0, keep=keep) == {}
    assert "training 1 of 1 runs (1 resumed)" in capsys.readouterr().out
    summary = json.loads((runs[0].folder(tmp_path) / "summary.json").read_text())
    assert summary["counters"]["frames"] == 320 and summary["config"]["algo"]["eps_decay_frames"] == 80
    assert summary["config"]["training"]["total_frames"] == 320
    assert run_state(runs[0], cfg, tmp_path, keep) == ("finished", 320)
