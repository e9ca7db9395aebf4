"""A newcomer's mistakes end in one line naming the problem (exit code 2); results reproduce from their seed."""
import json
from pathlib import Path

import pytest
import torch

from torchrl_hgat.checkpoint import load_checkpoint
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import train

TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160", "training.progress=false", "training.checkpoint_every=0",
        "training.eval_episodes=0", "training.logger=none"]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    return train(parse_overrides(TINY + ["training.total_frames=320", "training.updates_per_batch=2",
                                         f"training.out_dir={out}"]))["checkpoint"]


def one_line_error(capsys, argv, expected):
    assert cli_main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("torchrl-hgat: error:"), err
    assert expected in err, err


def test_bad_sizes_name_the_full_key(capsys, tmp_path, checkpoint):
    one_line_error(capsys, ["train", "env.num_envs=0", f"training.out_dir={tmp_path}"], "env.num_envs must be >= 1, got 0")
    one_line_error(capsys, ["evaluate", "--checkpoint", checkpoint, "--episodes", "2", "env.num_envs=0"],
                   "env.num_envs must be >= 1, got 0")
    one_line_error(capsys, ["train", "env=predator_prey", "env.n_prey=-1"], "env.n_prey must be >= 1, got -1")
    one_line_error(capsys, ["train", "env.obs_range=0"], "env.obs_range must be > 0, got 0.0")
    one_line_error(capsys, ["train", "env.n_uavs=2.5"], "env.n_uavs must be an int, got '2.5'")
    one_line_error(capsys, ["evaluate", "--checkpoint", checkpoint, "--episodes", "0"], "--episodes must be >= 1")


@pytest.mark.skipif(torch.cuda.is_available(), reason="the machine has CUDA")
def test_cuda_on_a_machine_without_it(capsys, tmp_path):
    one_line_error(capsys, ["train", "training.device=cuda", f"training.out_dir={tmp_path}"], "CUDA is not available")


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", None])
def test_broken_checkpoints_are_refused_everywhere(capsys, tmp_path, checkpoint, content):
    bad = tmp_path / "bad.pt"
    if content is None:  # a truncated checkpoint
        data = open(checkpoint, "rb").read()
        content = data[: len(data) // 2]
    bad.write_bytes(content)
    expected = "is not a readable torchrl_hgat checkpoint"
    one_line_error(capsys, ["evaluate", "--checkpoint", str(bad), "--episodes", "2"], expected)
    one_line_error(capsys, ["train", f"resume={bad}"], expected)
    one_line_error(capsys, ["tournament", "--predators", str(bad), "--prey", "random", "--episodes", "2",
                            "env.n_predators=2", "env.n_prey=2"], expected)
    torch.save({"weights": 1}, bad)
    one_line_error(capsys, ["evaluate", "--checkpoint", str(bad), "--episodes", "2"], "is not a torchrl_hgat checkpoint")


def test_resume_refuses_what_it_cannot_change_and_honours_the_rest(capsys, checkpoint):
    one_line_error(capsys, ["train", f"resume={checkpoint}", "env.n_uavs=5", "training.total_frames=640"],
                   "cannot change on resume: env.n_uavs=5 (checkpoint: 3)")
    one_line_error(capsys, ["train", f"resume={checkpoint}", "model.hidden=64", "training.total_frames=640"],
                   "model.hidden=64 (checkpoint: 32)")
    one_line_error(capsys, ["train", f"resume={checkpoint}", "env=predator_prey", "training.total_frames=640"],
                   "env=predator_prey (checkpoint: env=uav_recon)")
    assert cli_main(["train", f"resume={checkpoint}", "training.total_frames=480", "training.eval_episodes=0"]) == 0
    summary = json.loads((load_checkpoint_dir(checkpoint) / "summary.json").read_text())
    assert summary["counters"]["frames"] == 480 and "evaluation" not in summary


def load_checkpoint_dir(path):
    from pathlib import Path

    return Path(path).parent


def test_total_frames_rounds_up_to_whole_batches(tmp_path, capsys):
    summary = train(parse_overrides(TINY + ["training.total_frames=200", "training.updates_per_batch=1",
                                            f"training.out_dir={tmp_path}"]))
    assert summary["counters"]["frames"] == 320
    assert "training.total_frames=200 rounded up to 320" in capsys.readouterr().err


def test_export_writes_the_policy_alone(capsys, tmp_path, checkpoint):
    exported = tmp_path / "policy.pt"
    assert cli_main(["export", checkpoint, str(exported)]) == 0
    state, full = load_checkpoint(exported), load_checkpoint(checkpoint)
    assert set(state) >= {"config", "networks"} and "optimizers" not in state and "losses" not in state
    assert exported.stat().st_size < 0.5 * load_checkpoint_dir(checkpoint).joinpath("checkpoint.pt").stat().st_size
    for g, net in full["networks"].items():
        assert all(torch.equal(v, state["networks"][g][k]) for k, v in net.items())
    results = []
    for path in (checkpoint, exported):
        assert cli_main(["evaluate", "--checkpoint", str(path), "--episodes", "6", "--epsilon", "0.3"]) == 0
        results.append(capsys.readouterr().out.strip().splitlines()[-1].split(": ", 1))
    assert results[0][0] == f"checkpoint {checkpoint} on uav_recon (n_uavs=3, n_pois=10), eps=0.3, 6 episodes, seed 1000"
    assert results[0][1] == results[1][1]  # printed without --out, and identical
    one_line_error(capsys, ["train", f"resume={exported}", "training.total_frames=640"], "holds a policy only")
    # the run folder lies outside the working directory: the policy keeps its name, not the machine's path
    assert state["config"]["training"]["out_dir"] == Path(full["config"]["training"]["out_dir"]).name
    assert not Path(state["exported_from"]).is_absolute()


def test_exported_folders_are_relative_to_the_working_directory(tmp_path, monkeypatch):
    from torchrl_hgat.checkpoint import relative_path

    monkeypatch.chdir(tmp_path)
    assert relative_path(str(tmp_path / "runs" / "a")) == "runs/a"
    assert relative_path("runs/b") == "runs/b"
    assert relative_path(str(tmp_path.parent / "elsewhere" / "c")) == "c"


def test_evaluation_reproduces_from_its_seed(tmp_path, checkpoint):
    outs = [tmp_path / f"eval{i}.json" for i in range(3)]
    for out, seed in zip(outs, (7, 7, 8)):
        assert cli_main(["evaluate", "--checkpoint", checkpoint, "--episodes", "10", "--epsilon", "0.3",
                         "--seed", str(seed), "--chunk", "4", "--out", str(out)]) == 0
    metrics = [json.loads(p.read_text())["metrics"] for p in outs]
    assert metrics[0] == metrics[1] and metrics[0] != metrics[2]
    torch.rand(3)  # the global RNG state in between must not matter
    assert cli_main(["evaluate", "--baseline", "greedy", "--episodes", "5", "--seed", "3", "--out", str(outs[0]),
                     "env.n_uavs=3", "env.n_pois=10", "env.episode_length=10"]) == 0
    first = json.loads(outs[0].read_text())["metrics"]
    torch.rand(5)
    assert cli_main(["evaluate", "--baseline", "greedy", "--episodes", "5", "--seed", "3", "--out", str(outs[1]),
                     "env.n_uavs=3", "env.n_pois=10", "env.episode_length=10"]) == 0
    assert json.loads(outs[1].read_text())["metrics"] == first


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit):
        cli_main(["--help"])
    out = capsys.readouterr().out
    for command in ("train", "evaluate", "tournament", "export"):
        assert command in out


@pytest.mark.parametrize("argv, expected", [
    (["train", "env.n_uavs=10", "env.n_uavs=30"], "env.n_uavs is given twice (env.n_uavs=10, env.n_uavs=30)"),
    (["train", "resume=a.pt", "training.resume=b.pt"], "training.resume is given twice (resume=a.pt, training.resume=b.pt)"),
    (["train", "logger=csv", "logger=none"], "training.logger is given twice (logger=csv, logger=none)"),
    (["train", "algo=dqn", "algo=dgn"], "algo is given twice (algo=dqn, algo=dgn)"),
    (["evaluate", "--baseline", "random", "--episodes", "2", "env.n_uavs=3", "env.n_uavs=4"],
     "env.n_uavs is given twice (env.n_uavs=3, env.n_uavs=4)"),
    (["tournament", "--predators", "random", "--prey", "random", "--episodes", "2", "env.n_prey=2", "env.n_prey=3"],
     "env.n_prey is given twice (env.n_prey=2, env.n_prey=3)"),
    (["sweep", "--set", "model.hidden=8", "--set", "model.hidden=16", "--out", "never"],
     "model.hidden is given twice (model.hidden=8, model.hidden=16)"),
    (["reproduce", "--frames", "10", "--out", "never", "--set", "model.hidden=8", "model.hidden=16"],
     "model.hidden is given twice (model.hidden=8, model.hidden=16)"),
])
def test_a_key_given_twice_is_refused_in_one_line(capsys, argv, expected):
    one_line_error(capsys, argv, expected + ": give each key once")
    assert not Path("never").exists()


def test_a_recipe_of_layered_items_trains_with_each_key_once():
    """A recipe's item replaced by a later one is left out of what the launchers hand to ``torchrl-hgat train``
    (``last_wins``); a key given twice is refused only where the list is the user's (``once``)."""
    from torchrl_hgat.config import ConfigError, last_wins
    from torchrl_hgat.experiments.launch import launch_plan
    from torchrl_hgat.experiments.plan import Run

    assert last_wins(["model.hidden=128", "env.n_uavs=20", "model.hidden=64"]) == ["env.n_uavs=20", "model.hidden=64"]
    run = Run("r", "p", ("model.hidden=128", "env.n_uavs=3", "model.hidden=64"), 0)
    state, _, overrides = launch_plan(run, parse_overrides(list(run.overrides)), Path("never"))
    assert state == "new" and overrides[:2] == ["env.n_uavs=3", "model.hidden=64"]
    assert parse_overrides(["model.hidden=8", "model.hidden=16"]).model.hidden == 16
    with pytest.raises(ConfigError, match="model.hidden is given twice"):
        parse_overrides(["model.hidden=8", "model.hidden=16"], once=True)


@pytest.mark.parametrize("command, option", [("sweep", "--set"), ("sweep", "--grid"), ("reproduce", "--set")])
def test_repeated_list_options_add_up(command, option):
    """``--set a --set b`` keeps both items, as ``--set a b`` does; an option not given stays None."""
    from torchrl_hgat.cli import build_parser

    name, required = option.lstrip("-"), (["--frames", "10", "--out", "x"] if command == "reproduce" else [])
    apart = build_parser().parse_args([command, *required, option, "env.n_uavs=3", option, "model.hidden=8"])
    together = build_parser().parse_args([command, *required, option, "env.n_uavs=3", "model.hidden=8"])
    assert getattr(apart, name) == getattr(together, name) == ["env.n_uavs=3", "model.hidden=8"]
    assert getattr(build_parser().parse_args([command, *required]), name) is None


PP_TINY = ["env=predator_prey", "env.n_predators=3", "env.n_prey=2", "env.episode_length=10"]


def test_random_baseline_runs_on_every_env_beside_fixed_groups(tmp_path, capsys):
    """``--baseline random`` draws uniform actions for the groups that ``training.fixed_groups`` leaves free and
    runs the fixed ones' policies: the same figures as that composition evaluated by hand."""
    from tensordict.nn import TensorDictSequential

    from torchrl_hgat.evaluation import evaluate
    from torchrl_hgat.heuristics import RandomPolicy, predator_prey_heuristic

    out = tmp_path / "random.json"
    assert cli_main(["evaluate", "--baseline", "random", "--episodes", "6", "--chunk", "4", "--seed", "5", "--out",
                     str(out), *PP_TINY, "training.fixed_groups=prey=flee_nearest_predator"]) == 0
    written = json.loads(out.read_text())
    assert written["fixed_groups"] == "prey=flee_nearest_predator" and written["baseline"] == "random"
    cfg = parse_overrides(PP_TINY)

    def by_hand(env):
        drawn = RandomPolicy("predator", 5, generator=torch.Generator().manual_seed(0))
        return TensorDictSequential(drawn, predator_prey_heuristic("prey", cfg.env))

    expected = evaluate(lambda n, c: cfg.env.make(num_envs=n, seed=5 + c), by_hand, 6, chunk=4, seed=5)
    assert written["metrics"] == json.loads(json.dumps(expected))
    assert set(written["metrics"]) >= {"score", "caught"}
    capsys.readouterr()


@pytest.mark.parametrize("argv, expected", [
    (["--baseline", "greedy", *PP_TINY], "--baseline greedy runs on UAV recon only (--baseline random runs on every env"),
    (["--baseline", "greedy", "training.fixed_groups=uav=x"], "training.fixed_groups goes with --baseline random only"),
    (["--baseline", "random", *PP_TINY, "training.fixed_groups=prey=chase_nearest_prey"],
     "the fixed policies of group 'prey' of env=predator_prey are flee_nearest_predator"),
    (["--baseline", "random", "training.lr=0.1"], "evaluate takes env.* overrides only, env=NAME and "
                                                  "training.fixed_groups=..., got ['training.lr=0.1']"),
])
def test_bad_baseline_arguments_name_the_allowed_values(capsys, argv, expected):
    one_line_error(capsys, ["evaluate", "--episodes", "2", *argv], expected)
