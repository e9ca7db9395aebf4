"""torchrl_hgat.plots: every figure writes a non-empty image, GIFs hold every frame, the user's backend is left alone."""
import json
import os
import subprocess
import sys

import imageio.v2 as imageio
import numpy as np
import pytest

from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv
from torchrl_hgat.envs.render import render_uav_recon
from torchrl_hgat.heuristics import GreedyCoveragePolicy
from torchrl_hgat.modules import HGATActor, HGATQNet
from torchrl_hgat.plots import (
    plot_attention,
    plot_metric_bars,
    plot_training,
    read_history,
    rollout_gif,
    save_gif,
    score_heatmap,
)

PNG = b"\x89PNG\r\n\x1a\n"
HISTORY = [{"frames": 100 * i, "seconds": 2.0 * i, "episode/return": 0.1 * i, "episode/coverage": 0.02 * i,
            "episode/count": i} for i in range(1, 6)]
RESULT = {"episodes": 4, "scores": {p: {q: {"mean": m, "std": 0.1} for q, m in zip(("vb", "random"), ms)}
                                    for p, ms in (("vb", (0.4, 0.9)), ("heuristic", (0.2, 0.7)))}}


def is_png(path, min_bytes=2_000):
    data = open(path, "rb").read()
    return data[:8] == PNG and len(data) > min_bytes


def test_read_history_and_plot_training(tmp_path):
    (tmp_path / "history.jsonl").write_text("".join(json.dumps(r) + "\n" for r in HISTORY) + "\n")
    rows = read_history(tmp_path / "history.jsonl")
    assert rows == HISTORY
    for x in ("frames", "seconds"):
        path = plot_training({"fp32": rows, "bf16": rows[:3]}, tmp_path / "sub" / f"curves_{x}.png", x=x)
        assert path == tmp_path / "sub" / f"curves_{x}.png" and is_png(path)


def test_plot_metric_bars(tmp_path):
    results = {p: {"coverage": {"mean": 0.3, "std": 0.05}, "fairness": {"mean": 0.6, "std": 0.1}}
               for p in ("HGAT-VB", "random", "greedy")}
    assert is_png(plot_metric_bars(results, tmp_path / "bars.png", title="UAV recon"))


def test_score_heatmap(tmp_path):
    assert is_png(score_heatmap(RESULT, tmp_path / "table.png"))


def test_plot_attention(tmp_path):
    env = UAVReconEnv(num_envs=2, n_uavs=20, seed=0)
    net = HGATQNet.from_env(env, group="uav", hidden=16)
    assert is_png(plot_attention(net, env.reset(), tmp_path / "uav.png", agent=3, area_size=200.0), 10_000)
    pp = PredatorPreyEnv(num_envs=1, seed=0)
    prey = HGATActor.from_env(pp, group="prey", hidden=16, comm=False)
    assert is_png(plot_attention(prey, pp.reset(), tmp_path / "prey.png", agent=1), 10_000)


def test_save_gif_writes_every_frame(tmp_path):
    uavs, pois = np.array([[50.0, 50.0], [150.0, 120.0]]), np.array([[55.0, 50.0], [20.0, 180.0]])
    frames = [render_uav_recon(uavs, pois, np.array([i % 2 == 0, i % 3 == 0]), 200.0, 10.0, 30.0, title=f"t = {i}")
              for i in range(7)]
    save_gif(frames, tmp_path / "episode.gif", fps=5)
    back = imageio.mimread(tmp_path / "episode.gif")
    assert len(back) == 7 and back[0].shape[:2] == (480, 480)
    with pytest.raises(ValueError, match="at least one frame"):
        save_gif([], tmp_path / "x.gif")


def test_rollout_gif(tmp_path):
    env = UAVReconEnv(num_envs=2, n_uavs=4, n_pois=20, episode_length=6, seed=0)
    frames = rollout_gif(env, GreedyCoveragePolicy(), tmp_path / "uav.gif")
    assert len(frames) == 7                                # reset + 6 steps, stopped at done
    assert len(imageio.mimread(tmp_path / "uav.gif")) == 7
    pp = PredatorPreyEnv(num_envs=1, seed=0)
    frames = rollout_gif(pp, None, tmp_path / "pp.gif", max_steps=4)
    assert len(frames) == 5 and frames[-1].dtype == np.uint8


def backend_after(code: str, tmp_path) -> str:
    """matplotlib's backend printed by ``code`` run in a fresh interpreter whose user chose the svg backend."""
    env = {**os.environ, "MPLBACKEND": "svg", "OUT": str(tmp_path)}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                          check=True).stdout.split()


@pytest.mark.slow
def test_plots_leave_the_backend_alone(tmp_path):
    code = f"""
import os, sys, matplotlib
import torchrl_hgat.plots as P
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
from torchrl_hgat.envs import UAVReconEnv
from torchrl_hgat.modules import HGATQNet
out = os.environ["OUT"]
P.plot_training({{"a": {HISTORY!r}}}, out + "/t.png")
P.plot_metric_bars({{"a": {{"coverage": {{"mean": 0.3, "std": 0.1}}}}}}, out + "/b.png")
P.score_heatmap({RESULT!r}, out + "/h.png")
env = UAVReconEnv(num_envs=1, n_uavs=3, n_pois=5, episode_length=2, seed=0)
P.plot_attention(HGATQNet.from_env(env, group="uav", hidden=8), env.reset(), out + "/a.png")
P.rollout_gif(env, None, out + "/e.gif")
print(matplotlib.get_backend(), "matplotlib.pyplot" in sys.modules)
"""
    assert backend_after(code, tmp_path) == ["svg", "False", "svg", "False"]


@pytest.mark.slow
def test_importing_the_whole_package_leaves_the_backend_alone(tmp_path):
    code = """
import importlib, importlib.util, pkgutil, matplotlib
import torchrl_hgat, torchrl_hgat.envs
# torchrl_hgat.benchmarl needs the BenchMARL extra (its import says how to install it)
optional = () if importlib.util.find_spec("benchmarl") else ("torchrl_hgat.benchmarl",)
for pkg in (torchrl_hgat, torchrl_hgat.envs):
    for m in pkgutil.walk_packages(pkg.__path__, pkg.__name__ + ".", onerror=lambda name: None):
        if not m.name.endswith("__main__") and not m.name.startswith(optional):
            importlib.import_module(m.name)
print(matplotlib.get_backend())
"""
    assert backend_after(code, tmp_path) == ["svg"]
