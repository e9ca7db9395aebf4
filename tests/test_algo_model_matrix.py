"""Algorithm × model (``algo=NAME model=NAME``): every registered algorithm trains each model it declares and
refuses the others by name; HGAT under MAPPO's and IPPO's losses runs at any N; ``model=auto`` is the
algorithm's own network as before."""
import json
import math
from pathlib import Path

import pytest
import torch
from torch.distributions import Categorical

from torchrl_hgat.algorithms import ALGORITHMS, get_algorithm
from torchrl_hgat.algorithms._ppo import ValueHead
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import MODELS, ConfigError, from_dict, parse_overrides, to_dict
from torchrl_hgat.evaluation import evaluate_checkpoint
from torchrl_hgat.train import check_config

RESULTS = Path(__file__).resolve().parents[1] / "benchmarks" / "results"
TINY = ["env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20", "env.num_envs=4",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=80", "training.batch_size=32",
        "training.updates_per_batch=2", "training.total_frames=160", "training.warmup_frames=80",
        "training.eval_episodes=0", "training.logger=none", "training.checkpoint_every=0", "training.threads=1",
        "training.progress=false"]
PAIRS = [(name, model) for name, cls in sorted(ALGORITHMS.items()) if cls.__module__.startswith("torchrl_hgat.")
         for model in MODELS]


def _train(args, tmp_path, capsys) -> list[dict]:
    assert cli_main(["train", *args, *TINY, f"training.out_dir={tmp_path}"]) == 0, capsys.readouterr().err
    return [json.loads(line) for line in (tmp_path / "history.jsonl").read_text().splitlines()]


@pytest.mark.parametrize("name,model", PAIRS)  # about 20 s in all
def test_every_pair_trains_or_is_refused_by_name(name, model, tmp_path, capsys):
    if model not in ALGORITHMS[name].models:
        assert cli_main(["train", f"algo={name}", f"model={model}", *TINY, f"training.out_dir={tmp_path}"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        allowed = "|".join(ALGORITHMS[name].models)
        assert len(err) == 1 and f"model={model}: algo={name} trains model={allowed} only (" in err[0]
        return
    rows = _train([f"algo={name}", f"model={model}"], tmp_path, capsys)
    losses = [v for row in rows for k, v in row.items() if k.startswith("train/") and "_loss_" in k]
    assert rows[-1]["updates"] > 0 and losses and all(math.isfinite(v) for v in losses)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["config"]["model"]["name"] == model


def test_every_algorithm_declares_auto_and_ppo_takes_every_model():
    assert all(cls.models[0] == "auto" and set(cls.models) <= set(MODELS) for cls in ALGORITHMS.values())
    assert set(ALGORITHMS["mappo"].models) == set(ALGORITHMS["ippo"].models) == set(MODELS)


@pytest.mark.parametrize("frame", ["absolute", "egocentric"])
def test_hgat_mappo_trained_at_3_evaluates_at_6(frame, tmp_path, capsys):
    rows = _train(["algo=mappo", "model=hgat", f"model.frame={frame}"], tmp_path, capsys)
    assert all(math.isfinite(row["train/uav_loss_critic"]) for row in rows)
    result = evaluate_checkpoint(tmp_path / "checkpoint.pt", episodes=2, chunk=2, env_overrides=["env.n_uavs=6"])
    assert result["env"]["n_uavs"] == 6 and math.isfinite(result["metrics"]["coverage"]["mean"])


def test_the_stored_recurrent_state_gives_the_collected_log_probabilities():
    """The PPO loss recomputes each transition's log-probability from its stored GRU state, one step."""
    torch.manual_seed(0)
    cfg = parse_overrides(["algo=ippo", "model=hgat", *TINY])
    algorithm = check_config(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    env = algorithm.make_env(nets, num_envs=2, seed=0)
    with torch.no_grad():
        td = env.rollout(6, algorithm.collection_policy(nets, 0.0), break_when_any_done=False).reshape(-1)
        assert td.get(("uav", "actor_hidden")).abs().sum() > 0  # a carried state, not zeros
        assert ("uav", "padded_obs") not in td.keys(True)  # the HGAT reads the entity states and masks
        logits = nets["uav"].actor(td.exclude(("uav", "logits"))).get(("uav", "logits"))
    log_prob = Categorical(logits=logits).log_prob(td.get(("uav", "action")))
    torch.testing.assert_close(log_prob, td.get(("uav", "action_log_prob")))


def test_the_mappo_critic_reads_the_other_agents_and_the_ippo_critic_does_not():
    features = torch.randn(2, 3, 8)
    moved = features.clone()
    moved[:, 1:] += 1.0  # every agent but agent 0
    for centralised in (True, False):
        head = ValueHead(8, centralised)
        changed = not torch.allclose(head(features)[:, 0], head(moved)[:, 0])
        assert changed == centralised
        assert head(torch.randn(2, 7, 8)).shape == (2, 7, 1)  # any number of agents


def _state(cfg) -> dict:
    """The seeded state_dict of the uav group's network under ``cfg``."""
    torch.manual_seed(0)
    return get_algorithm(cfg).build_networks(cfg.env.make(num_envs=1))["uav"].state_dict()


@pytest.mark.parametrize("name,same", [("hgat_vb", "hgat"), ("mappo", "mlp")])
def test_model_auto_is_the_algorithm_own_network(name, same):
    base = [f"algo={name}", "env.n_uavs=3", "env.n_pois=5", "model.hidden=16"]
    auto, other = _state(parse_overrides(base)), _state(parse_overrides([*base, f"model={same}"]))
    assert list(auto) == list(other) and all(torch.equal(auto[k], other[k]) for k in auto)  # seeded: the same
    if name == "mappo":
        assert all(k.startswith(("actor.module.", "critic.module.")) for k in auto)  # the MultiAgentMLPs
        hgat = _state(parse_overrides([*base, "model=hgat"]))
        assert set(hgat) != set(auto)


def test_a_committed_checkpoint_without_model_name_loads_as_auto():
    state = load_checkpoint(RESULTS / "drgn" / "drgn_vb_uav_n20_s0.pt")
    assert "name" not in state["config"]["model"]
    cfg = checkpoint_config(state)
    assert cfg.model.name == "auto"
    nets = load_networks(state, cfg.env.make(num_envs=1))  # strict: the same keys and shapes as when trained
    assert set(nets) == set(state["networks"])
    old = to_dict(parse_overrides(["algo=mappo"]))
    del old["model"]["name"]
    assert from_dict(old).model.name == "auto"


def test_bad_pairs_and_unknown_models_are_refused_with_the_allowed_values(capsys):
    with pytest.raises(ConfigError, match=r"model=hgat: algo=qmix trains model=auto\|mlp only \(qmix's mixer reads "
                                          r"fixed-size agent inputs\)"):
        check_config(parse_overrides(["algo=qmix", "model=hgat"]))
    with pytest.raises(ConfigError, match=r"model must be one of \('auto', 'hgat', 'mlp'\), got 'foo'"):
        parse_overrides(["model=foo"])
    with pytest.raises(ConfigError, match=r"model.name cannot be set: choose the variant with model=NAME"):
        parse_overrides(["model.name=hgat"])
    with pytest.raises(SystemExit):
        cli_main(["train", "--help"])
    assert "model=auto|hgat|mlp" in capsys.readouterr().out
