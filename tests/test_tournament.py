"""Two-group training on predator–prey and the cross-play tournament on tiny checkpoints."""
import json

import pytest
import torch

from torchrl_hgat.checkpoint import load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import parse_overrides
from torchrl_hgat.train import train

TINY_PP = ["env=predator_prey", "env.num_envs=8", "env.n_predators=2", "env.n_prey=2", "env.area_size=40",
           "env.episode_length=15", "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=120",
           "training.batch_size=32",
           "training.warmup_frames=120", "training.updates_per_batch=3", "training.progress=false",
           "training.checkpoint_every=0"]


@pytest.fixture(scope="module")
def checkpoints(tmp_path_factory):
    """An HGAT-VB and an HGAT-AC run, both sides learning."""
    paths = []
    for seed, algo in enumerate(("hgat_vb", "hgat_ac")):
        out = tmp_path_factory.mktemp(algo)
        summary = train(parse_overrides(TINY_PP + [f"algo={algo}", f"training.out_dir={out}", f"training.seed={seed}",
                                                   "training.total_frames=480"]))
        paths.append(summary)
    return paths


@pytest.mark.parametrize("index, terms", [(0, ["loss_qvalue"]), (1, ["loss_actor", "loss_critic"])])
def test_both_groups_train_with_finite_changing_losses(checkpoints, index, terms):
    rows = [json.loads(line) for line in open(checkpoints[index]["history"])]
    for group in ("predator", "prey"):
        for term in terms:
            losses = [r[f"train/{group}_{term}"] for r in rows]
            assert all(torch.isfinite(torch.tensor(losses))) and len(set(losses)) == len(losses)
    assert checkpoints[index]["counters"]["updates"] == 3 * 4


def test_either_side_loads_alone(checkpoints):
    state = load_checkpoint(checkpoints[1]["checkpoint"])
    assert set(state["networks"]) == {"predator", "prey"}
    env = parse_overrides(["env=predator_prey", "env.n_prey=4"]).env.make(num_envs=1)
    prey = load_networks(state, env, groups=["prey"])
    assert list(prey) == ["prey"]
    for key, value in prey["prey"].state_dict().items():
        assert torch.equal(value, state["networks"]["prey"][key])
    with pytest.raises(ValueError, match="no network for group"):
        load_networks(state, env, groups=["wolf"])


def test_tournament_writes_its_table(checkpoints, tmp_path):
    a, b = checkpoints[0]["checkpoint"], checkpoints[1]["checkpoint"]
    out = tmp_path / "table.json"
    assert cli_main(["tournament", "--predators", f"A={a}", "heuristic", "random", "--prey", f"B={b}", "heuristic",
                     "--episodes", "4", "--out", str(out), "env.n_predators=2", "env.n_prey=2", "env.area_size=40",
                     "env.episode_length=15"]) == 0
    result = json.loads(out.read_text())
    assert list(result["scores"]) == ["A", "heuristic", "random"]
    for row in result["scores"].values():
        assert list(row) == ["B", "heuristic"]
        for cell in row.values():
            assert cell["n"] == 4 and 0.0 <= cell["mean"] <= 1.0
    assert {p: list(r) for p, r in result["caught"].items()} == {p: list(r) for p, r in result["scores"].items()}
    for p, row in result["caught"].items():
        for q, cell in row.items():  # a score above 0 means every prey fell in some episode
            assert cell["n"] == 4 and 0.0 <= cell["mean"] <= 1.0
            assert result["scores"][p][q]["mean"] == 0 or cell["mean"] >= 0.25
    text = out.with_suffix(".md").read_text().splitlines()
    scores, caught = text[2:2 + 5], text[2 + 5 + 3:]
    assert text[0].startswith("Score S") and text[2 + 5 + 1].startswith("Fraction of the prey caught")
    for table, cells in ((scores, result["scores"]), (caught, result["caught"])):
        assert table[0] == "| predator \\ prey | B | heuristic |" and len(table) == 2 + 3
        assert table[2] == f"| A | {cells['A']['B']['mean']:.3f} ± {cells['A']['B']['std']:.3f} | " \
                           f"{cells['A']['heuristic']['mean']:.3f} ± {cells['A']['heuristic']['std']:.3f} |"
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_heuristic_predators_beat_random_predators_on_a_small_world(tmp_path):
    out = tmp_path / "t.json"
    assert cli_main(["tournament", "--predators", "heuristic", "random", "--prey", "random", "--episodes", "32",
                     "--out", str(out), "env.area_size=40", "env.episode_length=50"]) == 0
    scores = json.loads(out.read_text())["scores"]
    assert scores["heuristic"]["random"]["mean"] > scores["random"]["random"]["mean"]


def test_tournament_rejects_unknown_sides(tmp_path):
    assert cli_main(["tournament", "--predators", "wolf", "--prey", "random", "--episodes", "1",
                     "--out", str(tmp_path / "x.json")]) == 2
