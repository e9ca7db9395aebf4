"""Named plans of ``torchrl-hgat sweep``: every registered plan checks out (every config it would train), the
command line's options beat the plan's, an unknown name is refused, ``--list-plans`` names them all, and a tiny
plan trains, evaluates and writes ``sweep.json`` through ``--plan``."""
import json

import pytest
import torch

from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.experiments import PLANS, Plan, metrics_of, plan_runs, with_options

TINY = ("env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160", "training.updates_per_batch=2", "training.total_frames=320",
        "training.checkpoint_every=0", "training.eval_episodes=0", "training.logger=none")


@pytest.mark.parametrize("name", list(PLANS))
def test_every_plan_builds_and_checks_every_config_it_would_train(name):
    plan = PLANS[name]
    assert plan.description and "\n" not in plan.description
    runs, configs = plan_runs(plan)  # each point's whole config checked, without training
    assert len(runs) == len(configs) * plan.seeds and len({r.name for r in runs}) == len(runs)
    assert all(plan.rank in metrics_of(cfg) for cfg in configs.values())
    if plan.seconds is not None:
        assert {cfg.training.time_limit_minutes for cfg in configs.values()} == {plan.seconds / 60}


def test_the_command_lines_options_replace_the_plans():
    plan = Plan("p", sets=("model.hidden=16", "training.lr=1e-3"), grid=("env.n_uavs=3,4", "model.heads=2,4"),
                seeds=3, seconds=60.0, episodes=8)
    assert with_options(plan) == plan
    given = with_options(plan, sets=["training.lr=3e-4", "env.n_uavs=5"], seeds=1, epsilons=[0.0])
    assert given.sets == ("model.hidden=16", "training.lr=3e-4", "env.n_uavs=5")
    assert given.grid == ("model.heads=2,4",) and given.seeds == 1 and given.epsilons == (0.0,)
    assert (given.episodes, given.seconds) == (8, 60.0)
    regrid = with_options(plan, grid=["model.hidden=16,32"])
    assert regrid.grid == ("model.hidden=16,32",) and regrid.sets == ("training.lr=1e-3",)
    assert with_options(plan, grid=[]).grid == ()
    assert with_options(plan, sets=["training.time_limit_minutes=2"]).seconds is None
    both = with_options(plan, sets=["model.heads=8"], grid=["model.heads=2,4"])  # the sweep refuses it, as without
    assert "model.heads=8" in both.sets and both.grid == ("model.heads=2,4",)  # a plan
    with pytest.raises(ValueError, match=r"--grid and --set both set \['model.heads'\]"):
        plan_runs(both)


def test_an_unknown_plan_is_refused_in_one_line_naming_the_plans(capsys, tmp_path):
    assert cli_main(["sweep", "--plan", "nope", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "'nope'" in err and all(name in err for name in PLANS), err
    assert not any(tmp_path.iterdir())


def test_list_plans_prints_every_plan_and_out_stays_required_without_a_plan(capsys):
    assert cli_main(["sweep", "--list-plans"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.partition(":")[0] for line in lines] == list(PLANS)
    with pytest.raises(SystemExit) as exit_:
        cli_main(["sweep", "--grid", "model.hidden=16,32"])
    assert exit_.value.code == 2 and "the following arguments are required: --out" in capsys.readouterr().err


def test_a_tiny_plan_trains_evaluates_and_writes_sweep_json_in_its_default_folder(monkeypatch, tmp_path, capsys):
    torch.set_num_threads(1)
    monkeypatch.setitem(PLANS, "tiny", Plan("a test plan", sets=TINY, seeds=2, episodes=2, epsilons=(0.3,)))
    monkeypatch.chdir(tmp_path)
    assert cli_main(["sweep", "--plan", "tiny", "--seeds", "1", "--workers", "0"]) == 0  # --seeds 1 beats 2
    assert "training 1 of 1 runs (0 resumed)" in capsys.readouterr().out
    result = json.loads((tmp_path / "runs" / "tiny" / "sweep.json").read_text())
    (point,) = result["points"]
    assert point["runs"] == ["base__seed-0"] and point["overrides"] == list(TINY) and point["frames"] == 320
    assert (result["episodes"], result["epsilons"], result["failed"]) == (2, [0.3], {})
    assert point["evaluations"]["0.3"]["coverage"]["episodes"] == 2
