"""Rendering: frame shape/dtype, what the drawing shows, and env.render (GIF writing: tests/test_plots.py)."""
import subprocess
import sys

import numpy as np
import pytest

from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv
from torchrl_hgat.envs.render import render_predator_prey, render_uav_recon

UAVS = np.array([[50.0, 50.0], [150.0, 120.0]])
POIS = np.array([[55.0, 50.0], [20.0, 180.0], [100.0, 100.0]])


def uav_frame(covered, **kw):
    return render_uav_recon(UAVS, POIS, np.array(covered), area_size=200.0, recon_range=10.0,
                            comm_range=30.0, **kw)


def test_uav_frame_shape_dtype_and_size():
    frame = uav_frame([True, False, False])
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    small = uav_frame([True, False, False], size=240)
    assert small.shape == (240, 240, 3)
    assert frame.min() < 100 and frame.max() > 200   # something dark drawn on a light background


def test_uav_frame_changes_when_a_poi_is_covered():
    before, after = uav_frame([True, False, False]), uav_frame([True, True, False])
    changed = np.argwhere((before != after).any(-1))
    assert len(changed) > 0
    # only around PoI 1 at (20, 180): the axes span 0.02..0.98 of the frame both ways
    x = 480 * (0.02 + 0.96 * 20 / 200)
    y = 480 * (1 - (0.02 + 0.96 * 180 / 200))
    assert np.abs(changed[:, 1] - x).max() < 12 and np.abs(changed[:, 0] - y).max() < 12


def test_uav_frame_draws_uavs_and_title():
    plain = uav_frame([False, False, False])
    empty = render_uav_recon(np.zeros((0, 2)), POIS, np.zeros(3, bool), 200.0, 10.0, 30.0)
    assert (plain != empty).any(-1).sum() > 500          # two recon discs and comm circles
    titled = uav_frame([False, False, False], title="t = 7")
    assert (titled[:25] != plain[:25]).any()             # the title line is drawn at the top


def test_uav_frame_rejects_a_flag_per_wrong_count():
    with pytest.raises(ValueError, match="expected 3"):
        uav_frame([True, False])


def test_predator_prey_frame_marks_eliminated_prey_differently():
    pred = np.array([[20.0, 20.0], [80.0, 30.0]])
    prey = np.array([[50.0, 70.0], [70.0, 80.0]])
    alive = render_predator_prey(pred, prey, np.array([True, True]), 100.0, 8.0)
    dead = render_predator_prey(pred, prey, np.array([True, False]), 100.0, 8.0)
    assert alive.shape == (480, 480, 3) and alive.dtype == np.uint8
    changed = np.argwhere((alive != dead).any(-1))
    x = 480 * (0.02 + 0.96 * 70 / 100)
    y = 480 * (1 - (0.02 + 0.96 * 80 / 100))
    assert len(changed) > 0
    assert np.abs(changed[:, 1] - x).max() < 12 and np.abs(changed[:, 0] - y).max() < 12
    green = (alive[..., 1] > 140) & (alive[..., 0] < 60) & (alive[..., 2] < 90)
    assert green.sum() > (((dead[..., 1] > 140) & (dead[..., 0] < 60) & (dead[..., 2] < 90)).sum())


def test_env_render_draws_world_0():
    env = UAVReconEnv(num_envs=2, n_uavs=4, n_pois=20, episode_length=6, seed=0)
    env.reset()
    frame = env.render()
    assert frame.shape == (480, 480, 3) and frame.dtype == np.uint8
    pp = PredatorPreyEnv(num_envs=1, seed=0)
    pp.reset()
    assert pp.render().shape == (480, 480, 3)


@pytest.mark.slow
def test_envs_render_without_the_models_or_the_plots():
    code = (
        "import sys\n"
        "from torchrl_hgat.envs import PredatorPreyEnv, UAVReconEnv\n"
        "for env in (UAVReconEnv(num_envs=1, seed=0), PredatorPreyEnv(num_envs=1, seed=0)):\n"
        "    env.reset(); env.render()\n"
        "print(sorted(m for m in sys.modules if m.startswith('torchrl_hgat.') and not m.startswith('torchrl_hgat.envs')))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "['torchrl_hgat.edges']"  # the neighbour-list type the envs share with the networks
