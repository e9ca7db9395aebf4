"""What a user sees while a command runs and when it ends: estimates said once (and again when the rate moves),
progress bars, final lines that name what was measured, tables and plots that say what they show."""
import json
from types import SimpleNamespace

import imageio.v2 as imageio
import pytest

from torchrl_hgat.bookkeeping import Estimate, RunLog, duration
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.evaluation import describe


def test_the_estimate_is_said_once_and_again_when_the_rate_moves():
    now, lines = [0.0], []
    estimate = Estimate(10_000, "frame", "training", clock=lambda: now[0], write=lines.append)
    assert estimate.update(100) is None  # the start of the measurement (after a first batch)
    for t, done in ((10, 200), (20, 300), (30, 320), (60, 350)):
        now[0] = t
        estimate.update(done)
    assert lines == ["training: 10 frames/s measured: about 16 min more",  # 9,800 frames at 10 a second
                     "training: 4.17 frames/s measured (the rate changed): about 39 min more"]  # 250 in 60 s


def test_the_estimate_honours_a_deadline_a_floor_and_slow_rates():
    lines = []
    limited = Estimate(1000, "frame", "training", write=lines.append, deadline=300.0)
    limited.update(0, now=0.0)
    limited.update(10, now=100.0)  # 9,900 s at this rate, but the time limit ends it at 300 s
    short = Estimate(100, "episode", "evaluation", write=lines.append)
    short.update(0, now=0.0)
    short.update(50, now=5.0)  # 5 s left: below the floor, nothing said
    jobs = Estimate(10, "job", "training 10 jobs", after=2, write=lines.append)
    jobs.update(0, now=0.0)
    jobs.update(1, now=100.0)  # fewer than `after` done
    jobs.update(2, now=200.0)
    assert lines == ["training: 10 s per frame measured: about 3 min more",  # 200 s: the time limit
                     "training 10 jobs: 100 s per job measured: about 13 min more"]
    fast = Estimate(1_000_000, "frame", "training", write=lines.append)
    fast.update(0, now=0.0)
    fast.update(30_800, now=10.0)
    assert lines[-1] == "training: 3,080 frames/s measured: about 5 min more"
    assert (duration(40), duration(1320), duration(12_240)) == ("40 s", "22 min", "3.4 h")


def test_the_progress_bar_shows_epsilon_only_for_algorithms_that_explore_by_it(tmp_path):
    from torchrl_hgat.algorithms import get_algorithm

    assert get_algorithm(parse_overrides(["algo=hgat_vb"])).explores_by_epsilon
    assert not get_algorithm(parse_overrides(["algo=mappo"])).explores_by_epsilon
    training = SimpleNamespace(log_every=1, logger="none", progress=True, total_frames=10)
    for show, expected in ((True, "coverage=0.5, eps=0.30"), (False, "coverage=0.5")):
        log = RunLog(tmp_path, training, {}, 0, show_epsilon=show)
        log.write({"frames": 5, "epsilon": 0.3, "episode/coverage": 0.5, "episode/count": 2}, 5)
        assert log.bar.postfix == expected
        log.close()


def test_final_lines_name_what_was_measured(capsys):
    metrics = {"coverage": {"mean": 0.5, "std": 0.25, "n": 4}}
    env = vars(parse_overrides(["env.n_uavs=3", "env.n_pois=10"]).env)
    assert describe({"checkpoint": "runs/x/checkpoint.pt", "env": env, "epsilon": 0.3, "episodes": 4, "seed": 1000,
                     "metrics": metrics}) == ("checkpoint runs/x/checkpoint.pt on uav_recon (n_uavs=3, n_pois=10), "
                                              "eps=0.3, 4 episodes, seed 1000: coverage 0.500 ± 0.250")
    assert cli_main(["evaluate", "--baseline", "greedy", "--episodes", "2", "env.n_uavs=3", "env.n_pois=10",
                     "env.episode_length=10"]) == 0
    assert capsys.readouterr().out.strip().startswith(
        "baseline greedy on uav_recon (n_uavs=3, n_pois=10), 2 episodes, seed 1000: coverage ")
    assert cli_main(["tournament", "--predators", "random", "--prey", "heuristic", "--episodes", "2",
                     "env.episode_length=10"]) == 0
    assert capsys.readouterr().out.strip().splitlines()[-1] == (
        "cross-play on predator_prey (n_predators=5, n_prey=5): 1 predator x 1 prey policies, eps=0, 2 episodes per "
        "pair, seed 2000")


def test_a_one_seed_sweep_table_shows_means_alone():
    from torchrl_hgat.experiments.aggregate import markdown

    entry = {"mean": 0.5, "std": 0.0, "values": [0.5], "seeds": [0], "episodes": 2}
    point = {"rank": 1, "point": "base", "overrides": ["model.hidden=8"], "seeds": [0], "frames": 320,
             "train_seconds": 3, "evaluations": {"0": {"coverage": entry}}}
    md = markdown({"points": [point], "rank": {"metric": "coverage", "epsilon": 0.0, "ascending": False},
                   "epsilons": [0.0], "episodes": 2, "eval_seed": 1000, "command": "torchrl-hgat sweep", "failed": {}})
    assert md.startswith("# Sweep: 1 points × 1 seed, ranked by coverage at epsilon 0 (highest first)")
    assert "Each cell is the run's mean over 2 seeded evaluation episodes" in md
    assert "| 1 | `base` | 0.500 | 1 | 320 | 3 |" in md and "±" not in md.split("## epsilon")[1]


def test_help_shows_no_markup(capsys):
    with pytest.raises(SystemExit):
        cli_main(["--help"])
    out = capsys.readouterr().out
    assert "``" not in out and "torchrl-hgat train resume=runs/x/checkpoint.pt" in out


def test_plots_label_their_axes_and_the_gif_names_its_marks(tmp_path):
    from torchrl_hgat.plots import axis_label, rollout_gif

    assert [axis_label(k) for k in ("episode/energy", "episode/coverage", "episode/uav_return")] == [
        "energy (lower is better)", "coverage", "uav return (mean over episodes)"]
    env = parse_overrides(["env.n_uavs=2", "env.n_pois=5", "env.episode_length=3"]).env.make(num_envs=1)
    frames = rollout_gif(env, None, tmp_path / "episode.gif")
    gif = imageio.mimread(tmp_path / "episode.gif")
    assert len(gif) == len(frames) and gif[0].shape[0] == frames[0].shape[0] + 44  # the legend strip underneath
    assert gif[0].shape[1] == frames[0].shape[1]
    strip = gif[0][frames[0].shape[0]:, :, :3]
    assert (strip < 200).any()  # the legend's marks and labels are drawn on it
