"""benchmarks/time_to_target.py: its analysis on hand-made curves (seconds to a target, linear between snapshots;
the value at a time; ratios; a target never reached), its command-line errors, and one tiny end-to-end run
(trained, snapshots evaluated, results written, a rerun that redoes nothing)."""
import json

import pytest

from benchmarks import time_to_target as ttt

CURVE = [(100.0, 0.2), (200.0, 0.4), (300.0, 0.5)]


def test_seconds_to_target_interpolates_the_first_crossing():
    assert ttt.seconds_to_target(CURVE, 0.45) == pytest.approx(250.0)
    assert ttt.seconds_to_target(CURVE, 0.3) == pytest.approx(150.0)
    assert ttt.seconds_to_target(CURVE, 0.4) == pytest.approx(200.0)  # met exactly at a snapshot
    assert ttt.seconds_to_target(CURVE, 0.5) == pytest.approx(300.0)
    # a curve that crosses, falls back and crosses again: the first crossing
    assert ttt.seconds_to_target([(100, 0.3), (200, 0.5), (300, 0.2), (400, 0.6)], 0.45) == pytest.approx(175.0)


def test_seconds_to_target_at_the_first_snapshot_and_never():
    assert ttt.seconds_to_target(CURVE, 0.1) == 100.0  # the first snapshot already meets it: no extrapolation to 0
    assert ttt.seconds_to_target(CURVE, 0.2) == 100.0
    assert ttt.seconds_to_target(CURVE, 0.51) is None
    assert ttt.seconds_to_target([], 0.1) is None


def test_value_at_interpolates_inside_the_snapshots_only():
    assert ttt.value_at(CURVE, 150.0) == pytest.approx(0.3)
    assert ttt.value_at(CURVE, 250.0) == pytest.approx(0.45)
    assert ttt.value_at(CURVE, 100.0) == pytest.approx(0.2)
    assert ttt.value_at(CURVE, 300.0) == pytest.approx(0.5)
    assert ttt.value_at(CURVE, 99.0) is None
    assert ttt.value_at(CURVE, 301.0) is None
    assert ttt.value_at([], 10.0) is None
    assert ttt.value_at([(60.0, 0.25)], 60.0) == 0.25


def test_ratios_against_the_reference():
    assert ttt.ratio(250.0, 500.0) == 0.5
    assert ttt.ratio(None, 500.0) is None and ttt.ratio(250.0, None) is None and ttt.ratio(1.0, 0.0) is None
    ref = ttt.analyse(CURVE, [0.3, 0.45, 0.6], [150, 250])
    fast = ttt.analyse([(50.0, 0.2), (100.0, 0.4), (150.0, 0.5)], [0.3, 0.45, 0.6], [150, 250])
    assert ref == {"seconds_to_target": {"0.3": pytest.approx(150.0), "0.45": pytest.approx(250.0), "0.6": None},
                   "value_at": {"150": pytest.approx(0.3), "250": pytest.approx(0.45)}}
    assert fast["seconds_to_target"] == {"0.3": pytest.approx(75.0), "0.45": pytest.approx(125.0), "0.6": None}
    assert fast["value_at"] == {"150": pytest.approx(0.5), "250": None}  # 250 s is after its last snapshot
    r = ttt.ratios(fast, ref)
    assert r["seconds_to_target"] == {"0.3": pytest.approx(0.5), "0.45": pytest.approx(0.5), "0.6": None}
    assert r["value_at"] == {"150": pytest.approx(0.5 / 0.3), "250": None}
    assert ttt.ratios(ref, ref)["seconds_to_target"] == {"0.3": 1.0, "0.45": 1.0, "0.6": None}


def test_a_ratio_bound_where_only_one_run_reaches_the_target():
    assert ttt.seconds_ratio_bound(300.0, None, 1200.0, 1000.0) == ["<", 0.3]  # the reference never got there
    assert ttt.seconds_ratio_bound(None, 400.0, 1200.0, 1000.0) == [">", 3.0]  # this run never got there
    assert ttt.seconds_ratio_bound(300.0, 400.0, 1200.0, 1000.0) is None  # the exact ratio exists
    assert ttt.seconds_ratio_bound(None, None, 1200.0, 1000.0) is None


def test_parse_setting():
    assert ttt.parse_setting("recipe=") == ("recipe", [])
    assert ttt.parse_setting("big=training.batch_size=512,training.updates_per_batch=32") == \
        ("big", ["training.batch_size=512", "training.updates_per_batch=32"])
    assert ttt.parse_setting("v=env=vmas,env.kwargs=a=1,b=2,model.hidden=8") == \
        ("v", ["env=vmas", "env.kwargs=a=1,b=2", "model.hidden=8"])  # a value holding commas stays whole


@pytest.mark.parametrize("argv, words", [
    (["--setting", "a="], "--setting: give at least 2"),
    (["--setting", "a=", "--setting", "a=model.hidden=8"], "--setting a is given twice"),
    (["--setting", "a=", "--setting", "b=model.hiden=8"], "--setting b: unknown config key 'model.hiden'"),
    (["--setting", "a=", "--setting", "b c=model.hidden=8"], "--setting takes NAME=KEY=VALUE"),
    (["--setting", "a=", "--setting", "b=hidden=8"], "is not a KEY=VALUE override"),
    (["--setting", "a=", "--setting", "b=training.seed=3"], "--setting b cannot set"),
    (["--setting", "a=", "--setting", "b=training.time_limit_minutes=3"], "--minutes"),
    (["--setting", "a=", "--setting", "b=", "--metric", "reward"], "--metric must be one of ['coverage'"),
    (["--setting", "a=", "--setting", "b=", "--epsilons", "2"], "--epsilons take values in [0, 1]"),
    (["--setting", "a=", "--setting", "b=", "--workers", "-1"], "--workers must be >= 0"),
])
def test_bad_input_is_one_error_line(argv, words, tmp_path, capsys):
    assert ttt.main([*argv, "--runs", str(tmp_path / "r"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("time_to_target.py: error: ") and words in err[0], err
    assert not (tmp_path / "r").exists()


TINY = ["--set", "model.hidden=16", "--set", "env.num_envs=2", "--set", "env.n_uavs=4", "--set", "env.n_pois=10",
        "--set", "env.episode_length=20", "--set", "training.frames_per_batch=40", "--set", "training.warmup_frames=40",
        "--set", "training.batch_size=16", "--set", "training.updates_per_batch=4", "--set", "training.logger=none",
        "--set", "model.dtype=fp32", "--minutes", "0.06", "--snapshot-minutes", "0.02", "--episodes", "2",
        "--targets", "0.05", "2", "--at-seconds", "1.5", "1000", "--workers", "0",
        "--setting", "ref=", "--setting", "heads1=model.heads=1"]


@pytest.mark.slow
def test_a_tiny_run_writes_consistent_results_and_resumes(tmp_path, capsys):
    runs, out = tmp_path / "runs", tmp_path / "out"
    argv = [*TINY, "--runs", str(runs), "--out", str(out)]
    assert ttt.main(argv) == 0
    result = json.loads((out / "time_to_target.json").read_text())
    assert result["reference"] == "ref" and result["mode"] == "pairs" and result["failed"] == {}
    assert {"cpu", "cores", "load_average", "load_average_end", "torch", "torchrl", "tensordict"} <= set(result["machine"])
    assert result["command"].startswith("python -m benchmarks.time_to_target ")
    assert result["library"]["path"]
    [group] = result["groups"]
    assert group["group"] == "pair-heads1" and [r["setting"] for r in group["runs"]] == ["ref", "heads1"]
    for run in group["runs"]:
        folder = runs / "runs" / run["run"]
        snaps = sorted(folder.glob("checkpoint_*min.pt"))
        assert snaps and not list(out.glob("**/*.pt"))  # run folders stay under --runs
        for eps in ("0.3", "0"):
            curve = run["curves"][eps]
            assert len(curve) == len(snaps)
            seconds = [c[0] for c in curve]
            assert seconds == sorted(seconds) and seconds[0] >= 0.02 * 60
            assert [c[1] for c in curve] == sorted(c[1] for c in curve) and curve[-1][1] <= run["counters"]["frames"]
            assert all(0 <= c[2] <= 1 for c in curve)
            assert run["figures"][eps] == ttt.analyse([(s, v) for s, _, v, _ in curve], [0.05, 2], [1.5, 1000])
            assert run["figures"][eps]["seconds_to_target"]["2"] is None  # coverage never reaches 2
            assert run["figures"][eps]["value_at"]["1000"] is None  # after the last snapshot
            ref = group["runs"][0]["figures"][eps]
            rat = dict(run["ratios"][eps])
            bound = rat.pop("seconds_to_target_bound")
            assert rat == ttt.ratios(run["figures"][eps], ref) and bound["2"] is None
        assert run["counters"]["train_seconds"] >= 0.06 * 60
    md = (out / "time_to_target.md").read_text()
    assert "| pair-heads1 | ref | 0 |" in md and "| pair-heads1 | heads1 | 0 |" in md and "## eps = 0.3" in md
    assert "not reached" in md
    assert (out / "time_to_target_uav_recon.png").stat().st_size > 0
    capsys.readouterr()
    assert ttt.main(argv) == 0  # the same command again: nothing trains or evaluates
    printed = capsys.readouterr().out
    assert "training 0 of 2 runs" in printed and "evaluating 0 of" in printed
    assert json.loads((out / "time_to_target.json").read_text())["groups"] == result["groups"]
    capsys.readouterr()
    assert ttt.main([*argv, "--report"]) == 0  # only the results, rewritten the same
    assert "training" not in capsys.readouterr().out
    assert json.loads((out / "time_to_target.json").read_text())["groups"] == result["groups"]
