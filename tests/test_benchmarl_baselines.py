"""benchmarks/benchmarl_baselines.py: a tiny end-to-end run through BenchMARL's Experiment (UAV recon x MAPPO/IQL x
HGAT/MLP, one seed, subprocesses as the full benchmark) and its report, the skip of finished runs, the restore of
an interrupted run from BenchMARL's checkpoint, the 2N "cannot run" record, and the argument errors."""
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

if importlib.util.find_spec("benchmarl") is None:  # not importorskip: a failing `import benchmarl` must fail here
    pytest.skip("BenchMARL is not installed (pip install --no-deps benchmarl==1.5.2)", allow_module_level=True)
pytest.importorskip("torch_geometric")  # BenchMARL's GNN
pytest.importorskip("vmas")  # the VMAS tasks

from benchmarks import benchmarl_baselines as bb  # noqa: E402
from benchmarks.common import ROOT, machine  # noqa: E402

#: tiny sizes: 3 UAVs, 6 PoIs, 10-step episodes, 2 worlds, batches of 40 frames, 1-2 updates, 16 hidden units
TINY = ["task.n_uavs=3", "task.n_pois=6", "task.episode_length=10", "hgat.hidden=16", "hgat.heads=2",
        "mlp.num_cells=[16]", "experiment.on_policy_n_envs_per_worker=2", "experiment.off_policy_n_envs_per_worker=2",
        "experiment.on_policy_collected_frames_per_batch=40", "experiment.off_policy_collected_frames_per_batch=40",
        "experiment.on_policy_minibatch_size=20", "experiment.on_policy_n_minibatch_iters=1",
        "experiment.off_policy_n_optimizer_steps=2", "experiment.off_policy_train_batch_size=16",
        "experiment.checkpoint_interval=40"]


def tiny_args(out: Path, frames: int = 40, *extra: str):
    return bb.parse_args(["--frames", str(frames), "--seeds", "1", "--episodes", "2", "--tasks", "uav_recon",
                          "--out", str(out), *extra, "--set", *TINY])


@pytest.mark.slow
def test_end_to_end_writes_the_report(tmp_path):
    out = tmp_path / "bm"
    argv = ["--frames", "40", "--seeds", "1", "--episodes", "2", "--workers", "1", "--tasks", "uav_recon",
            "--algorithms", "mappo", "iql", "--models", "hgat", "mlp", "--out", str(out), "--results",
            str(tmp_path / "keep"), "--set", *TINY]
    proc = subprocess.run([sys.executable, "-m", "benchmarks.benchmarl_baselines", *argv], capture_output=True,
                          text=True, cwd=tmp_path, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.count("] done uav_recon_") == 4 and "4 of 4 runs to train" in proc.stdout

    data = json.loads((out / "benchmarl_baselines.json").read_text())
    assert set(data) == {"command", "machine", "settings", "seeds", "train_hours", "run_load", "overrides", "runs",
                         "table"}
    assert data["command"].startswith("python -m benchmarks.benchmarl_baselines --frames 40")
    assert "--out DIR --results KEEP" in data["command"] and str(tmp_path) not in json.dumps(data)  # no machine path
    assert sorted(p.stem for p in (tmp_path / "keep").iterdir()) == sorted(data["runs"])
    assert set(data["machine"]) == {"cpu", "cores", "load_average", "busy_cores", "torch_threads", "python", "torch",
                                    "torchrl", "tensordict", "benchmarl", "torch_geometric", "vmas", "load_average_end"}
    assert data["settings"] == {"frames": {"uav_recon": 40}, "episodes": 2, "set": TINY}
    assert data["overrides"]["experiment"]["uav_recon"]["max_n_frames"] == 40
    assert data["overrides"]["hgat"] == {"obs_hgat": True, "comm": True, "attn_impl": "auto", "frame": "egocentric",
                                         "attention": "sparse", **bb.HGAT, "hidden": 16, "heads": 2}

    names = {f"uav_recon_{a}_{m}_s0" for a in ("mappo", "iql") for m in ("hgat", "mlp")}
    assert set(data["runs"]) == names
    for name, run in data["runs"].items():
        assert set(run) == {"task", "algorithm", "model", "seed", "n", "frames", "iterations", "train_seconds",
                            "run_seconds", "load_average", "restored_from", "eval", "history"}
        assert (run["n"], run["frames"], run["iterations"], run["restored_from"]) == (3, 40, 1, None)
        assert [h["frames"] for h in run["history"]] == [40] and {"return", "coverage"} <= set(run["history"][0])
        at_n = run["eval"]["n"]
        assert (at_n["n"], at_n["episodes"]) == (3, 2) and {"mean", "std"} == set(at_n["return"])
        assert 0.0 <= at_n["coverage"]["mean"] <= 1.0
        at_2n = run["eval"]["2n"]
        if run["model"] == "hgat":  # size-free: the state dict loads at 2N
            assert at_2n["n"] == 6 and "cannot_run" not in at_2n and set(at_2n["coverage"]) == {"mean", "std"}
        else:  # the padded observation is sized for N
            assert at_2n["n"] == 6 and "return" not in at_2n
            assert "torch.Size([16, 24])" in at_2n["cannot_run"] and "torch.Size([16, 36])" in at_2n["cannot_run"]
        assert not list((out / "runs" / name).glob("*/checkpoints"))  # removed once the result is written

    table = data["table"]["uav_recon"]
    assert set(table) == {"mappo hgat", "mappo mlp", "iql hgat", "iql mlp"}
    for key, row in table.items():
        assert row["at_n"]["return"]["seeds"] == 1 and set(row["at_n"]) == {"return", "coverage"}
        if key.endswith("mlp"):
            assert row["at_2n"] is None and "torch.Size([16, 24])" in row["cannot_run"]
        else:
            assert row["cannot_run"] is None and set(row["at_2n"]) == {"return", "coverage"}

    md = (out / "benchmarl_baselines.md").read_text()
    assert "**uav_recon** (N = 3, group `uav`, 40 frames per run)" in md
    assert "| algorithm | model | return | coverage | return at 2N = 6 | coverage at 2N = 6 | train s / run |" in md
    lines = [line for line in md.splitlines() if line.startswith(("| MAPPO", "| IQL"))]
    assert [line.split(" | ")[:2] for line in lines] == [["| MAPPO", "MLP"], ["| MAPPO", "HGAT"], ["| IQL", "MLP"],
                                                         ["| IQL", "HGAT"]]  # the order of ALGORITHMS x MODELS
    assert all(line.count("cannot run") == (2 if "MLP" in line else 0) for line in lines)
    assert "Cannot run at 2N (MAPPO MLP, IQL MLP)" in md and str(tmp_path) not in md
    assert (out / "curves_frames.png").stat().st_size > 0


def test_finished_runs_are_skipped_and_others_are_not(tmp_path, monkeypatch, capsys):
    args = tiny_args(tmp_path)
    runs = bb.plan(["uav_recon"], ["mappo"], ["mlp", "hgat"], 1)
    for run in runs:
        (tmp_path / "runs" / run.name).mkdir(parents=True)
        (tmp_path / "runs" / run.name / "result.json").write_text(json.dumps({"settings": bb.settings(args, run.task)}))
    assert all(bb.finished(r, args, tmp_path) for r in runs)
    assert not bb.finished(runs[0], tiny_args(tmp_path, 80), tmp_path)  # other frames: redone
    monkeypatch.setattr(bb.subprocess, "run", lambda *a, **k: pytest.fail("a finished run was started"))
    bb.train_runs(runs, args, tmp_path, [])
    assert "0 of 2 runs to train (2 done already" in capsys.readouterr().out


def test_results_kept_elsewhere_count_as_done_and_reach_the_run_folder(tmp_path, monkeypatch, capsys):
    keep = tmp_path / "keep"
    args = tiny_args(tmp_path / "out", 40, "--results", str(keep))
    runs = bb.plan(["uav_recon"], ["mappo"], ["mlp", "hgat"], 1)
    keep.mkdir()
    kept = {"settings": bb.settings(args, "uav_recon"), "run": runs[0].name}
    (keep / f"{runs[0].name}.json").write_text(json.dumps(kept))
    (keep / f"{runs[1].name}.json").write_text(json.dumps({"settings": bb.settings(tiny_args(tmp_path, 80), "uav_recon")}))
    assert bb.finished(runs[0], args, tmp_path / "out")
    assert json.loads((tmp_path / "out" / "runs" / runs[0].name / "result.json").read_text()) == kept
    assert not bb.finished(runs[1], args, tmp_path / "out")  # kept with other frames: redone
    assert not bb.finished(runs[0], tiny_args(tmp_path / "other"), tmp_path / "other")  # no --results: not looked up


@pytest.mark.slow
def test_a_finished_run_is_copied_to_results(tmp_path):
    keep = tmp_path / "keep"
    args = tiny_args(tmp_path / "out", 40, "--results", str(keep))
    run = bb.Run("uav_recon", "iql", "mlp", 0)
    result = bb.train_one(run, args, tmp_path / "out")
    assert json.loads((keep / f"{run.name}.json").read_text()) == json.loads(json.dumps(result, default=str))


def test_an_interrupted_run_is_restored_from_its_checkpoint(tmp_path, monkeypatch):
    args = tiny_args(tmp_path, 80)  # two batches of 40, a checkpoint after each
    run = bb.Run("uav_recon", "iql", "hgat", 0)
    collected = bb.History.on_batch_collected

    def interrupt_in_the_second_batch(self, batch):
        collected(self, batch)
        if self.experiment.total_frames > 40:
            raise KeyboardInterrupt

    monkeypatch.setattr(bb.History, "on_batch_collected", interrupt_in_the_second_batch)
    with pytest.raises(KeyboardInterrupt):
        bb.train_one(run, args, tmp_path)
    folder = tmp_path / "runs" / run.name
    checkpoint = bb.latest_checkpoint(folder)
    assert checkpoint.name == "checkpoint_40.pt" and not (folder / "result.json").exists()

    monkeypatch.setattr(bb.History, "on_batch_collected", collected)
    result = bb.train_one(run, args, tmp_path)
    assert result["restored_from"] == checkpoint.relative_to(tmp_path).as_posix()
    assert (result["frames"], result["iterations"]) == (80, 2)
    assert [h["frames"] for h in result["history"]] == [40, 80]  # the first from the checkpoint
    assert bb.latest_checkpoint(folder) is None and bb.finished(run, args, tmp_path)


def test_a_policy_sized_for_n_records_cannot_run(tmp_path):
    """MLP on UAV recon: its first layer takes the padded observation of N UAVs; HGAT's state dict loads at 2N."""
    args = tiny_args(tmp_path)
    sets = bb.parse_sets(args.set, ["uav_recon"], ["iql"])
    for model, fits in (("mlp", False), ("hgat", True)):
        run = bb.Run("uav_recon", "iql", model, 0)
        exp = bb.make_experiment(run, 40, 2, sets, tmp_path / model)
        result = bb.evaluate_at(run, args, sets, 6, exp.policy.state_dict())
        exp.close()
        if fits:
            assert result["n"] == 6 and result["episodes"] == 2 and "cannot_run" not in result
        else:
            assert result["n"] == 6 and "return" not in result  # the first layer: 16 x (4 + 4 x 2 + 2 x 6) at N = 3
            assert "torch.Size([16, 24])" in result["cannot_run"] and "torch.Size([16, 36])" in result["cannot_run"]


@pytest.mark.parametrize("argv, expected", [
    (["--tasks", "discovery", "mpe"], ["argument --tasks", "invalid choice: 'mpe'", "discovery", "navigation",
                                       "uav_recon"]),
    (["--algorithms", "qmix"], ["argument --algorithms", "invalid choice: 'qmix'", "mappo", "iql"]),
    (["--models", "gru"], ["argument --models", "invalid choice: 'gru'", "mlp", "gnn", "hgat"]),
    (["--seeds", "0"], ["argument --seeds: must be >= 1, got 0"]),
    (["--set", "model.hidden=3"], ["--set takes SECTION.FIELD=VALUE with SECTION one of experiment, algorithm, task, "
                                   "mlp, gnn, hgat; got 'model.hidden=3'"]),
    (["--set", "hgat.hiden=3"], ["--set hgat.hiden: no such field for the selected runs; hgat fields: attention, "
                                 "attn_impl, comm, frame, gru, heads, hidden, n_hops, obs_hgat"]),
    (["--tasks", "navigation", "--set", "task.n_uavs=3"], ["--set task.n_uavs: no such field", "n_agents"]),
])
def test_bad_arguments_name_the_argument_and_the_allowed_values(argv, expected, capsys):
    with pytest.raises(SystemExit) as exit_:
        bb.parse_args(["--frames", "40", *argv])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and all(part in err for part in expected), err


def _ev(ret, covered, std=0.5):
    return {"episodes": 2, "return": {"mean": ret, "std": std}, "covered": {"mean": covered, "std": std / 10}}


def test_references_add_random_and_the_best_constant_action_to_the_table(tmp_path):
    """``--references``: a random row and the constant action of the highest return at N, in the task's columns,
    and the runs benchmarks.benchmarl_references matched to a constant action."""
    policies = {w: {"+x": _ev(0.5 + k, 0.05), "-x": _ev(0.75 + k, 0.1), "+y": _ev(0.25, 0.02), "-y": _ev(0.0, 0.0),
                    "none": _ev(0.125, 0.01), "random": _ev(0.375, 0.04)} for w, k in (("n", 0.0), ("2n", 1.0))}
    refs = {"episodes": 2, "tasks": {"discovery": {
        "n": {"n": 5, "policies": policies["n"]}, "2n": {"n": 10, "policies": policies["2n"]},
        "matches": [{"run": "discovery_mappo_mlp_s0", "action": "-x", "at_2n": False}]}}}
    path = tmp_path / "references.json"
    path.write_text(json.dumps(refs))
    out = tmp_path / "out"
    args = bb.parse_args(["--frames", "600", "--seeds", "1", "--episodes", "2", "--tasks", "discovery", "--algorithms",
                          "mappo", "--models", "mlp", "--out", str(out), "--references", str(path)])
    run = bb.Run("discovery", "mappo", "mlp", 0)
    result = {"run": run.name, "task": "discovery", "algorithm": "mappo", "model": "mlp", "seed": 0, "n": 5,
              "frames": 600, "iterations": 1, "train_seconds": 10.0, "run_seconds": 12.0, "load_average": [1.0],
              "restored_from": None, "eval": {"n": {"n": 5, **_ev(0.75, 0.1)}, "2n": {"n": 10, **_ev(1.5, 0.2)}},
              "history": [{"frames": 600, "return": 0.5, "covered": 0.05}]}
    (out / "runs" / run.name).mkdir(parents=True)
    (out / "runs" / run.name / "result.json").write_text(json.dumps(result))
    data = bb.report([run], args, out, {"command": "test", "machine": machine(bb.PACKAGES)})

    assert data["references"]["discovery"]["constant"] == {"name": "-x", **{w: policies[w]["-x"] for w in ("n", "2n")}}
    md = (out / "benchmarl_baselines.md").read_text()
    assert "| MAPPO | MLP | 0.750 ± 0.500 | 0.100 ± 0.050 | 1.500 ± 0.500 | 0.200 ± 0.050 | 10 |" in md
    assert "| reference | random | 0.375 ± 0.500 | 0.040 ± 0.050 | 0.375 ± 0.500 | 0.040 ± 0.050 | – |" in md
    assert "| reference | constant -x | 0.750 ± 0.500 | 0.100 ± 0.050 | 1.750 ± 0.500 | 0.100 ± 0.050 | – |" in md
    assert "constant action's figures at N: discovery_mappo_mlp_s0 (-x, at N only)." in md


@pytest.mark.parametrize("content, expected", [
    (None, "is not a references.json of benchmarks.benchmarl_references"),
    ({"episodes": 64, "tasks": {}}, "argument --references: evaluated with 64 episodes, --episodes is 2"),
])
def test_bad_references_name_the_argument(tmp_path, content, expected, capsys):
    path = tmp_path / "references.json"
    if content is not None:
        path.write_text(json.dumps(content))
    with pytest.raises(SystemExit) as exit_:
        bb.parse_args(["--frames", "40", "--episodes", "2", "--references", str(path)])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and expected in err, err


def test_frames_per_task():
    """``--frames F TASK=F``: F for every task, TASK=F overrides that task's; a finished run of one task is skipped
    whatever the frames of the others."""
    args = bb.parse_args(["--frames", "162000", "uav_recon=60000"])
    assert args.frames == {"discovery": 162000, "navigation": 162000, "uav_recon": 60000}
    assert bb.settings(args, "uav_recon")["frames"] == 60000 and bb.settings(args, "navigation")["frames"] == 162000
    assert bb.frames_text(args.frames) == "discovery 162,000, navigation 162,000, uav_recon 60,000"
    assert bb.frames_text(bb.parse_args(["--frames", "40"]).frames) == "40"
    only = bb.parse_args(["--frames", "navigation=600", "--tasks", "navigation"])
    assert only.frames == {"navigation": 600}
    assert bb.settings(only, "navigation") == bb.settings(bb.parse_args(["--frames", "600", "uav_recon=9"]),
                                                          "navigation")


@pytest.mark.parametrize("frames, expected", [
    (["uav=60000"], "argument --frames: 'uav=60000' names no task; tasks: discovery, navigation, uav_recon"),
    (["0"], "argument --frames: takes F or TASK=F with F an integer >= 1, got '0'"),
    (["navigation=lots"], "argument --frames: takes F or TASK=F with F an integer >= 1, got 'navigation=lots'"),
    (["uav_recon=60000"], "argument --frames: no frames for discovery, navigation: give F for every task or TASK=F"),
])
def test_bad_frames_name_the_argument_and_the_tasks(frames, expected, capsys):
    with pytest.raises(SystemExit) as exit_:
        bb.parse_args(["--frames", *frames])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and expected in err, err


def test_every_set_adds_its_overrides():
    """``--set a --set b`` keeps both (as ``--set a b``), not the last one only."""
    apart = bb.parse_args(["--frames", "40", "--set", "hgat.comm=false", "--set", "hgat.obs_hgat=false"])
    together = bb.parse_args(["--frames", "40", "--set", "hgat.comm=false", "hgat.obs_hgat=false"])
    assert apart.set == together.set == ["hgat.comm=false", "hgat.obs_hgat=false"]
    assert bb.parse_sets(apart.set, apart.tasks, apart.algorithms)["hgat"] == {"comm": False, "obs_hgat": False}


@pytest.mark.parametrize("name, n, d, metric, state", [("DISCOVERY", 5, 19, "covered", 4),
                                                       ("NAVIGATION", 3, 18, None, 6)])  # + the own goal
def test_vmas_entity_task_gives_vmas_observation_and_the_entity_layout(name, n, d, metric, state):
    """``VmasEntityTask``: BenchMARL's VMAS yaml, VMAS's own observation in the spec (what BenchMARL's ``VmasTask``
    gives its MLP and GNN), the entity layout beside it for HGAT, the metric as info."""
    import torch
    from benchmarl.environments import VmasTask
    from torchrl.envs import Compose, TransformedEnv

    from torchrl_hgat.benchmarl import HgatConfig, VmasEntityTask

    task = VmasEntityTask[name].get_task()
    assert task.config == VmasTask[name].get_from_yaml().config
    base = task.get_env_fun(2, False, 0, "cpu")()
    env = TransformedEnv(base, Compose(*task.get_env_transforms(base)))
    assert list(task.observation_spec(env).keys(True, True)) == [("agent", "observation")]
    td = env.reset()
    vmas = torch.stack([base._env.scenario.observation(a) for a in base._env.world.agents], dim=1)
    assert td["agent", "observation"].shape == (2, n, d) and torch.equal(td["agent", "observation"], vmas)
    assert td["entities", "agent"].shape == (2, n, state) and td["agent", "obs_mask", "agent"].shape == (2, n, n)
    assert (task.info_spec(env) is None) == (metric is None)
    if metric is not None:
        assert td["info", metric].shape == (2, 1)
    model = HgatConfig.for_task(task, hidden=16, heads=2)
    assert model.observes["agent"] == list(td["agent", "obs_mask"].keys())
