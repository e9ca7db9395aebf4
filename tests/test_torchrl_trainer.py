"""examples/torchrl_trainer.py: HGAT-VB trained by TorchRL's own Trainer and hooks, on tiny worlds."""
import importlib.util
from pathlib import Path

import pytest
import torch

from torchrl_hgat.config import parse_overrides

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "torchrl_trainer.py"
TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160"]


def load_example():
    spec = importlib.util.spec_from_file_location("torchrl_trainer_example", EXAMPLE)  # examples/ is no package
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow
def test_the_trainer_stores_flat_transitions_and_lowers_the_td_loss(tmp_path):
    """Against a fixed target (no target copy during the test), the Trainer's updates fit the TD targets of
    the first batch stored; every frame reaches the buffer as a one-step transition without acting entries."""
    torch.set_num_threads(1)
    example = load_example()
    cfg = parse_overrides(TINY + ["training.total_frames=640", "training.updates_per_batch=60",
                                  "algo.target_update_interval=100000"])
    run = example.build_trainer(cfg, out_dir=tmp_path, verbose=False)
    probe = {}

    def snapshot():  # pre_optim_steps of the first batch: it is stored, no update has run yet
        if not probe:
            probe["data"] = run.buffer[:].clone()
            with torch.no_grad():
                probe["before"] = run.loss(probe["data"].clone())["loss_qvalue"].item()

    run.trainer.register_op("pre_optim_steps", snapshot)
    run.trainer.train()

    with torch.no_grad():
        after = run.loss(probe["data"].clone())["loss_qvalue"].item()
    assert after < 0.75 * probe["before"], (probe["before"], after)  # 0.56-0.58 over seeds 0-2

    assert run.trainer.collected_frames == 640 and len(run.buffer) == 640 and probe["data"].shape == (160,)
    stored = run.buffer[:]
    keys = set(stored.keys(True, True))
    assert {("uav", "hidden"), ("next", "uav", "hidden"), ("next", "uav", "reward"), ("uav", "action")} <= keys
    assert not {("uav", "action_value"), ("uav", "chosen_action_value"), ("uav", "episode_reward"),
                ("next", "uav", "episode_reward")} & keys
    assert not any(k[0] in ("metrics", "collector") or k[:2] == ("next", "metrics")
                   for k in keys if isinstance(k, tuple))
    assert stored["next", "uav", "reward"].shape == (640, 3, 1)
    assert stored["next", "truncated"].sum().item() == 640 // 20  # one episode end per 20 steps, as collected

    assert len(run.history) == 4 and all(0.0 <= h["episode/coverage"] <= 1.0 for h in run.history)
    eps = [m.eps.item() for m in run.policy.modules() if hasattr(m, "eps")]
    assert eps == [torch.tensor(run.algo.epsilon_at(640)).item()]
    assert len((tmp_path / "hgat_vb" / "scalars" / "loss_qvalue.csv").read_text().splitlines()) == 4


def test_main_trains_and_ends_with_a_one_line_result(tmp_path, capsys):
    torch.set_num_threads(1)
    result = load_example().main(["--frames", "320", "--out", str(tmp_path), "--eval-episodes", "4",
                                  *TINY, "training.updates_per_batch=2"])
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last.startswith("result: 320 frames") and "greedy evaluation" in last
    assert result["frames"] == 320 and result["eval"]["coverage"]["n"] == 4
    assert (tmp_path / "networks.pt").exists()
