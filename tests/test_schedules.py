"""Learning-rate schedules (``training.lr_schedule``) and soft target updates of the Q-learning algorithms
(``algo.target_tau``)."""
import json
import math

import pytest
import torch
from torchrl.objectives import HardUpdate, SoftUpdate

from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.train import check_config

TINY = ["env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20", "env.num_envs=4",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=80", "training.batch_size=32",
        "training.updates_per_batch=2", "training.total_frames=400", "training.warmup_frames=80",
        "training.eval_episodes=0", "training.logger=none", "training.checkpoint_every=0", "training.threads=1",
        "training.progress=false"]


def test_lr_at_by_hand():
    t = parse_overrides(["training.lr=1e-3", "training.lr_end=1e-4", "training.total_frames=1000"]).training
    assert [t.lr_at(f) for f in (0, 500, 2000)] == [1e-3] * 3  # constant
    t.lr_schedule = "linear"
    assert t.lr_at(0) == 1e-3 and math.isclose(t.lr_at(250), 1e-3 - 0.25 * 9e-4) and t.lr_at(1000) == 1e-4
    assert t.lr_at(5000) == 1e-4  # after total_frames: lr_end
    t.lr_schedule = "cosine"
    assert t.lr_at(0) == 1e-3 and math.isclose(t.lr_at(500), 5.5e-4) and math.isclose(t.lr_at(1000), 1e-4)


def test_a_run_updates_at_the_scheduled_rate(tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", *TINY, "training.lr=1e-3", "training.lr_schedule=linear", "training.lr_end=0",
            f"training.out_dir={out}"]
    assert cli_main(args) == 0, capsys.readouterr().err
    rows = [json.loads(line) for line in (out / "history.jsonl").read_text().splitlines()]
    assert [row["frames"] for row in rows] == [80, 160, 240, 320, 400]
    assert [row["lr"] for row in rows] == pytest.approx([1e-3 * (1 - f / 400) for f in (80, 160, 240, 320, 400)])
    state = torch.load(out / "checkpoint.pt", weights_only=False)
    # the last batch's updates ran at the rate of 400 frames: 0
    assert state["optimizers"]["uav"]["param_groups"][0]["lr"] == 0.0
    constant = tmp_path / "constant"
    assert cli_main(["train", *TINY, f"training.out_dir={constant}"]) == 0
    assert "lr" not in json.loads((constant / "history.jsonl").read_text().splitlines()[0])  # histories as before


@pytest.mark.parametrize("name", ["hgat_vb", "dqn", "iql"])
def test_soft_target_update_moves_the_target_by_tau(name):
    torch.manual_seed(0)
    cfg = parse_overrides([f"algo={name}", "algo.target_tau=0.25", *TINY])
    algorithm = check_config(cfg)
    net = algorithm.build_networks(cfg.env.make(num_envs=1))["uav"]
    loss = algorithm.make_loss("uav", net)
    updater = algorithm.make_target_updater(loss)
    assert isinstance(updater, SoftUpdate)
    updater.init_()
    with torch.no_grad():
        for p in loss.value_network_params.values(True, True):
            p.add_(1.0)  # online = target + 1
    before = loss.target_value_network_params.clone()
    updater.step()
    learned = [k for k, p in loss.value_network_params.items(True, True) if isinstance(p, torch.nn.Parameter)]
    assert learned
    for key in learned:  # the buffers (state scales) are constants
        torch.testing.assert_close(loss.target_value_network_params.get(key), before.get(key) + 0.25)
    hard = check_config(parse_overrides([f"algo={name}", *TINY]))
    assert isinstance(hard.make_target_updater(hard.make_loss("uav", net)), HardUpdate)


def test_bad_schedule_and_tau_are_refused_with_the_allowed_values():
    with pytest.raises(ConfigError, match=r"training.lr_schedule must be one of \('constant', 'linear', 'cosine'\), "
                                          r"got 'step'"):
        parse_overrides(["training.lr_schedule=step"])
    with pytest.raises(ConfigError, match=r"algo.target_tau must be <= 1, got 1.5"):
        parse_overrides(["algo.target_tau=1.5"])
