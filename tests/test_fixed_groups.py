"""``training.fixed_groups``: a group runs a registered fixed policy (``torchrl_hgat.heuristics.FIXED_POLICIES``)
and learns nothing; the checkpoint holds the learning groups only and evaluates with the same fixed policy."""
import json

import pytest
import torch
from tensordict.nn import TensorDictSequential

from torchrl_hgat.algorithms import get_algorithm
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import ConfigError, parse_overrides, to_dict
from torchrl_hgat.evaluation import evaluate, evaluate_checkpoint
from torchrl_hgat.heuristics import (FIXED_POLICIES, FixedGroups, FixedPolicy, FleeNearestAdversary, FleeNearestPrey,
                                     fixed_groups)
from torchrl_hgat.train import check_config

TINY = ["env.num_envs=4", "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=40",
        "training.total_frames=80", "training.updates_per_batch=2", "training.batch_size=16",
        "training.warmup_frames=40", "training.eval_episodes=0", "training.checkpoint_every=0",
        "training.logger=none", "training.progress=false", "training.threads=1"]
PP = ["env=predator_prey", "env.n_predators=2", "env.n_prey=2", "env.episode_length=10"]


def _train_and_evaluate(tmp_path, overrides, learner: str, fixed: str, heuristic):
    """Train ``overrides`` (``fixed`` runs ``heuristic``), check the checkpoint holds ``learner`` only, and that
    ``evaluate_checkpoint`` and ``torchrl-hgat evaluate`` give the figures of the learned policy followed by
    ``heuristic``, whose actions the fixed group takes on the same states."""
    assert cli_main(["train", *overrides, *TINY, f"training.out_dir={tmp_path}"]) == 0
    ckpt = tmp_path / "checkpoint.pt"
    state = load_checkpoint(ckpt)
    assert list(state["networks"]) == list(state["losses"]) == list(state["optimizers"]) == [learner]
    rows = [json.loads(line) for line in open(tmp_path / "history.jsonl")]
    assert rows[-1]["updates"] == 4 and f"episode/{fixed}_return" in rows[-1]
    assert not any(k.startswith(f"train/{fixed}_") for row in rows for k in row)

    result = evaluate_checkpoint(ckpt, 4, epsilon=0.0, seed=3)
    cfg = checkpoint_config(state)
    algorithm = get_algorithm(cfg)
    nets = load_networks(state, cfg.env.make(num_envs=1))
    for net in nets.values():
        net.eval()
    by_hand = evaluate(lambda n, c: algorithm.make_env(nets, num_envs=n, seed=3 + c),
                       lambda env: TensorDictSequential(algorithm.policy(nets, 0.0), heuristic), 4, seed=3)
    assert result["metrics"] == by_hand
    td = algorithm.with_fixed(algorithm.policy(nets, 0.0))(algorithm.make_env(nets, num_envs=3, seed=5).reset())
    assert torch.equal(td[fixed, "action"], heuristic(td.clone())[fixed, "action"])
    out = tmp_path / "eval.json"
    assert cli_main(["evaluate", "--checkpoint", str(ckpt), "--episodes", "4", "--epsilon", "0", "--seed", "3",
                     "--out", str(out)]) == 0
    assert json.loads(out.read_text())["metrics"] == by_hand


def test_predator_prey_with_fleeing_prey_trains_the_predators_only(tmp_path):
    cfg = parse_overrides(PP).env
    heuristic = FleeNearestPrey(max_speed=cfg.prey_max_speed, acc=cfg.prey_max_speed / 2, area_size=cfg.area_size)
    _train_and_evaluate(tmp_path, [*PP, "training.fixed_groups=prey=flee_nearest_predator"], "predator", "prey",
                        heuristic)


def test_vmas_simple_tag_with_a_fleeing_good_agent_trains_the_adversaries_only(tmp_path):
    pytest.importorskip("vmas", reason="env=vmas needs vmas")
    _train_and_evaluate(tmp_path, ["env=vmas", "env.scenario=simple_tag", "env.max_steps=10", "algo=iql",
                                   "training.fixed_groups=agent=flee_nearest_adversary"], "adversary", "agent",
                        FleeNearestAdversary())


@pytest.mark.parametrize("value, words", [
    ("prey", ["must be GROUP=POLICY", "'prey'", "flee_nearest_predator"]),
    ("wolf=flee_nearest_predator", ["'wolf' is no agent group", "predator, prey"]),
    ("prey=chase_nearest_prey", ["prey=chase_nearest_prey", "are flee_nearest_predator", "flee_nearest_adversary"]),
    ("prey=nope", ["prey=nope", "are flee_nearest_predator"]),
    ("prey=flee_nearest_predator,prey=flee_nearest_predator", ["'prey' twice"]),
    ("predator=chase_nearest_prey,prey=flee_nearest_predator", ["every group (predator, prey)", "must learn"]),
])
def test_bad_values_are_refused_in_one_line(value, words):
    with pytest.raises(ConfigError) as err:
        check_config(parse_overrides([*PP, f"training.fixed_groups={value}"]))
    message = str(err.value)
    assert "\n" not in message and message.startswith("training.fixed_groups") and all(w in message for w in words)


def test_a_policy_whose_inputs_the_env_lacks_is_refused(capsys, monkeypatch):
    radar = FleeNearestPrey()
    radar.in_keys = [("prey", "state"), ("prey", "radar")]
    monkeypatch.setitem(FIXED_POLICIES, "flee_nearest_predator", FixedPolicy("predator_prey", "prey", lambda c: radar))
    args = [*PP, "training.fixed_groups=prey=flee_nearest_predator"]
    assert cli_main(["train", *args, *TINY, "training.out_dir=unused"]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "flee_nearest_predator reads" in err and "radar" in err


def test_the_chase_and_flee_policies_run_without_masks():
    """They apply the env's mask rule themselves where the env emits no masks (env.masks=none)."""
    for fixed in ("prey=flee_nearest_predator", "predator=chase_nearest_prey"):
        check_config(parse_overrides([*PP, "env.masks=none", f"training.fixed_groups={fixed}"]))


def test_an_empty_value_is_every_group_learning():
    cfg = parse_overrides([*PP, "training.fixed_groups="])
    algorithm = check_config(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1, seed=0))
    assert list(nets) == ["predator", "prey"]
    policy = algorithm.policy(nets, 0.0)
    assert algorithm.with_fixed(policy) is policy
    # a checkpoint stored before the option existed has it empty; one of the former algo=NAME_vs_flee sets it
    old = to_dict(parse_overrides([*PP, "algo=iql"]))
    del old["training"]["fixed_groups"]
    assert checkpoint_config({"config": old}).training.fixed_groups == ""
    old["algo"]["name"] = "iql_vs_flee"
    cfg = checkpoint_config({"config": old})
    assert (cfg.algo.name, cfg.training.fixed_groups) == ("iql", "agent=flee_nearest_adversary")


def test_the_text_is_parsed_once_into_a_typed_value():
    cfg = parse_overrides([*PP, "training.fixed_groups= prey = flee_nearest_predator ,"])
    fixed = fixed_groups(cfg)
    assert fixed == FixedGroups((("prey", "flee_nearest_predator"),)) and fixed is fixed_groups(cfg)
    assert "prey" in fixed and "predator" not in fixed and bool(fixed)
    assert not fixed_groups(parse_overrides(PP)) and FixedGroups.parse("") == FixedGroups()
