"""benchmarks/frame_transfer.py: the cases it plans, the table it aggregates (hand-made evaluations), and one
tiny end-to-end run that resumes."""
import json
from pathlib import Path

import pytest

from benchmarks import frame_transfer
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import train

TINY = ["env.num_envs=2", "env.n_uavs=4", "env.n_pois=24", "env.area_size=89.4427", "env.episode_length=10",
        "model.hidden=16", "model.dtype=fp32", "model.frame=egocentric", "training.frames_per_batch=20",
        "training.batch_size=4", "training.warmup_frames=20", "training.updates_per_batch=1",
        "training.total_frames=40", "training.checkpoint_every=0", "training.eval_episodes=0",
        "training.logger=none", "training.progress=false"]


@pytest.fixture(scope="module")
def ego(tmp_path_factory):
    """A tiny egocentric HGAT-VB checkpoint trained at N = 4."""
    out = tmp_path_factory.mktemp("ego")
    return Path(train(parse_overrides([*TINY, f"training.out_dir={out}"]))["checkpoint"])


def test_episodes_fall_with_n_and_labels_collect_their_seeds():
    assert [frame_transfer.episodes_at(n, 64) for n in (20, 100, 1000, 10000)] == [64, 25, 2, 1]
    labels = frame_transfer.parse_checkpoints(["a=x0.pt", "b=y.pt", "a=x1.pt"])
    assert labels == {"a": [Path("x0.pt"), Path("x1.pt")], "b": [Path("y.pt")]}
    with pytest.raises(SystemExit, match="LABEL=PATH"):
        frame_transfer.parse_checkpoints(["x.pt"])


def test_cases_and_table_by_hand(tmp_path):
    labels = {"ego": [Path("e0.pt"), Path("e1.pt")]}
    cases = frame_transfer.cases(labels, [20, 1000], [0.0], 64, tmp_path)
    assert [c[0] for c in cases] == ["ego_0_n20_eps0", "ego_1_n20_eps0", "random_n20_eps0", "greedy_n20_eps0",
                                     "ego_0_n1000_eps0", "ego_1_n1000_eps0", "random_n1000_eps0", "greedy_n1000_eps0"]
    coverage = {"ego_0_n20_eps0": 0.4, "ego_1_n20_eps0": 0.2, "ego_0_n1000_eps0": 0.3, "ego_1_n1000_eps0": 0.15,
                "random_n20_eps0": 0.1, "greedy_n20_eps0": 0.35}
    for name, value in coverage.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(
            {"episodes": 2, "metrics": {"coverage": {"mean": value, "std": 0.01, "n": 2}}}))
    rows = {(r["policy"], r["n"]): r for r in frame_transfer.table(labels, cases, [20, 1000], [0.0])}
    assert rows[("ego", 20)]["value"] == pytest.approx(0.3) and rows[("ego", 20)]["seed_spread"] == pytest.approx(0.1)
    assert rows[("ego", 1000)]["value"] == pytest.approx(0.225) and rows[("ego", 1000)]["kept"] == pytest.approx(0.75)
    assert ("random", 1000) not in rows and rows[("greedy", 20)]["value"] == pytest.approx(0.35)  # not evaluated
    text = frame_transfer.markdown(list(rows.values()), [20, 1000], "cmd")
    assert "| ego | 0 | 0.300 ± 0.100 | 0.225 ± 0.075 (75%) |" in text
    assert "| random | 0 | 0.100 ± 0.000 | not run |" in text


@pytest.mark.slow
def test_a_tiny_run_writes_its_table_and_resumes(tmp_path, capsys, ego):
    args = ["--checkpoint", f"ego={ego}", f"ego={ego}", "--sizes", "4", "8", "--epsilons", "0", "--episodes", "2",
            "--workers", "0", "--out", str(tmp_path)]
    assert frame_transfer.main(args) == 0
    result = json.loads((tmp_path / "transfer.json").read_text())
    ego = [r for r in result["rows"] if r["policy"] == "ego"]
    assert [r["n"] for r in ego] == [4, 8] and all(r["seeds"] == 2 for r in ego)
    assert all(r["seed_spread"] == 0 for r in ego)  # the same checkpoint twice: the same seeded episodes
    assert (tmp_path / "transfer.png").stat().st_size > 0 and "| ego | 0 |" in (tmp_path / "transfer.md").read_text()
    capsys.readouterr()
    assert frame_transfer.main(args) == 0
    assert "evaluating 0 of 8 cases" in capsys.readouterr().out


def test_the_vmas_task_evaluates_discovery_next_to_random(tmp_path):
    task = frame_transfer.TASKS["vmas_discovery"]
    assert task.env == ("env=vmas",) and task.world(1000) == ["env.scenario=discovery", "env.n_agents=1000", "env.n_targets=1400",
                                "env.kwargs=x_semidim=14.1421,y_semidim=14.1421"]
    cases = frame_transfer.cases({"ego": [Path("e.pt")]}, [5, 1000], [0.0], 64, tmp_path, task.baselines)
    assert [(c[0], c[4]) for c in cases] == [("ego_0_n5_eps0", 64), ("random_n5_eps0", 64), ("ego_0_n1000_eps0", 2),
                                             ("random_n1000_eps0", 2)]
    for name, value in {"ego_0_n5_eps0": 0.8, "ego_0_n1000_eps0": 0.6, "random_n5_eps0": 0.2}.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(
            {"episodes": 2, "metrics": {"covered": {"mean": value, "std": 0.01, "n": 2}}}))
    rows = {(r["policy"], r["n"]): r for r in frame_transfer.table({"ego": [Path("e.pt")]}, cases, [5, 1000], [0.0],
                                                                   task)}
    assert rows[("ego", 1000)]["value"] == pytest.approx(0.6) and rows[("ego", 1000)]["kept"] == pytest.approx(0.75)
    assert ("random", 1000) not in rows and rows[("random", 5)]["value"] == pytest.approx(0.2)
