"""Algorithm × model (``algo=NAME model=NAME critic_model=NAME``): every registered algorithm trains each model and
critic model it declares and refuses the others by name; HGAT under MAPPO's and IPPO's losses runs at any N;
``model=auto`` is the algorithm's own network as before."""
import json
import math

import pytest
import torch
from torch.distributions import Categorical

from torchrl_hgat.algorithms import ALGORITHMS, get_algorithm
from torchrl_hgat.algorithms._ppo import ValueHead, state_and_next_values
from torchrl_hgat.checkpoint import checkpoint_config, load_checkpoint, load_networks
from torchrl_hgat.cli import main as cli_main
from torchrl_hgat.config import CRITIC_MODELS, MODELS, ConfigError, from_dict, parse_overrides, to_dict
from torchrl_hgat.evaluation import evaluate_checkpoint
from torchrl_hgat.train import check_config

TINY = ["env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20", "env.num_envs=4",
        "model.hidden=16", "model.dtype=fp32", "training.frames_per_batch=80", "training.batch_size=32",
        "training.updates_per_batch=2", "training.total_frames=160", "training.warmup_frames=80",
        "training.eval_episodes=0", "training.logger=none", "training.checkpoint_every=0", "training.threads=1",
        "training.progress=false"]
OURS = sorted(name for name, cls in ALGORITHMS.items() if cls.__module__.startswith("torchrl_hgat."))
PAIRS = [(name, model) for name in OURS for model in MODELS]
CRITIC_PAIRS = [(name, critic) for name in OURS for critic in CRITIC_MODELS if critic != "auto"]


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


@pytest.mark.parametrize("name,critic", CRITIC_PAIRS)
def test_every_critic_model_trains_or_is_refused_by_name(name, critic, tmp_path, capsys):
    cls = ALGORITHMS[name]
    args = [f"algo={name}", f"critic_model={critic}", *TINY, f"training.out_dir={tmp_path}"]
    if critic not in cls.critic_models:
        assert cli_main(["train", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        allowed = "|".join(cls.critic_models)
        assert len(err) == 1 and f"critic_model={critic}: algo={name} trains critic_model={allowed} only (" in err[0]
        return
    rows = _train([f"algo={name}", f"critic_model={critic}"], tmp_path, capsys)
    assert rows[-1]["updates"] > 0 and all(math.isfinite(v) for row in rows for k, v in row.items()
                                           if k.startswith("train/") and "_loss_" in k)
    assert load_checkpoint(tmp_path / "checkpoint.pt")["config"]["model"]["critic"] == critic


def test_every_algorithm_declares_auto_and_ppo_takes_every_model():
    assert all(cls.models[0] == "auto" and set(cls.models) <= set(MODELS) for cls in ALGORITHMS.values())
    assert all(cls.critic_models[0] == "auto" and set(cls.critic_models) <= set(CRITIC_MODELS)
               for cls in ALGORITHMS.values())
    assert set(ALGORITHMS["mappo"].models) == set(ALGORITHMS["ippo"].models) == set(MODELS) - {"dgn"}
    assert set(ALGORITHMS["mappo"].critic_models) == set(CRITIC_MODELS)
    for name in ("hgat_vb", "dqn", "dgn", "iql"):  # any Q-network under any Q-learning loss
        assert set(ALGORITHMS[name].models) == set(MODELS)


@pytest.mark.parametrize("actor,critic", [("hgat", "mlp"), ("mlp", "hgat")])
def test_ppo_actor_and_critic_models_are_chosen_apart(actor, critic):
    base = ["algo=mappo", "env.n_uavs=3", "env.n_pois=5", "model.hidden=16"]
    net = get_algorithm(parse_overrides([*base, f"model={actor}", f"critic_model={critic}"])).build_networks(
        parse_overrides(base).env.make(num_envs=1))["uav"]
    hgat, mlp = parse_overrides([*base, "model=hgat"]), parse_overrides([*base, "model=mlp"])
    nets = {name: get_algorithm(c).build_networks(c.env.make(num_envs=1))["uav"] for name, c in
            (("hgat", hgat), ("mlp", mlp))}
    assert set(net.actor.state_dict()) == set(nets[actor].actor.state_dict())
    assert set(net.critic.state_dict()) == set(nets[critic].critic.state_dict())


@pytest.mark.parametrize("name", ["hgat_vb", "iql"])
def test_a_q_learning_loss_trains_dgn_and_hgat_networks(name):
    base = [f"algo={name}", "env.n_uavs=3", "env.n_pois=5", "model.hidden=16"]
    for model, keys in (("dgn", {"encoder.0.weight", "q_head.weight"}), ("hgat", set())):
        cfg = parse_overrides([*base, f"model={model}"])
        algorithm = get_algorithm(cfg)
        net = algorithm.build_networks(cfg.env.make(num_envs=1))["uav"]
        assert keys <= set(net.state_dict()) and algorithm.bf16 == (model == "hgat")
    dgn = parse_overrides(["algo=dgn", "model=dgn", "env.n_uavs=3", "env.n_pois=5", "model.hidden=16"])
    torch.manual_seed(0)
    own = get_algorithm(parse_overrides(["algo=dgn", "env.n_uavs=3", "env.n_pois=5", "model.hidden=16"]))
    state = own.build_networks(dgn.env.make(num_envs=1))["uav"].state_dict()
    torch.manual_seed(0)
    other = get_algorithm(parse_overrides([*base, "model=dgn"])).build_networks(dgn.env.make(num_envs=1))["uav"]
    assert all(torch.equal(state[k], v) for k, v in other.state_dict().items())  # algo=dgn's own network, seeded


def test_dgn_relation_regulariser_needs_the_dgn_network():
    with pytest.raises(ValueError, match=r"algo.relation_coef=0.03 regularises DGN's relation attention: it needs "
                                         r"model=auto or dgn, got model=hgat"):
        check_config(parse_overrides(["algo=dgn", "model=hgat", "algo.relation_coef=0.03"]))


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


def test_a_checkpoint_without_model_name_loads_as_auto():
    """Checkpoints written before ``model.name`` existed (an HGAT-VB's, the field taken out)."""
    built = parse_overrides(["model.hidden=16"])
    config = to_dict(built)
    del config["model"]["name"]
    state = {"config": config, "networks": {g: n.state_dict() for g, n in
                                            get_algorithm(built).build_networks(built.env.make(num_envs=1)).items()}}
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
    with pytest.raises(ConfigError, match=r"model must be one of \('auto', 'hgat', 'mlp', 'dgn'\), got 'foo'"):
        parse_overrides(["model=foo"])
    with pytest.raises(ConfigError, match=r"critic_model must be one of \('auto', 'hgat', 'mlp'\), got 'dgn'"):
        parse_overrides(["critic_model=dgn"])
    with pytest.raises(ConfigError, match=r"model.critic cannot be set: choose the critic with critic_model=NAME"):
        parse_overrides(["model.critic=hgat"])
    with pytest.raises(ConfigError, match=r"critic_model=mlp: algo=hgat_ac trains critic_model=auto\|hgat only"):
        check_config(parse_overrides(["algo=hgat_ac", "critic_model=mlp"]))
    with pytest.raises(ConfigError, match=r"model.name cannot be set: choose the variant with model=NAME"):
        parse_overrides(["model.name=hgat"])
    with pytest.raises(SystemExit):
        cli_main(["train", "--help"])
    out = capsys.readouterr().out
    assert "model=auto|hgat|mlp|dgn" in out and "critic_model=auto|hgat|mlp" in out


@pytest.mark.parametrize("name,env_args", [("mappo", ["env=uav_recon", *(o for o in TINY if o.startswith("env.")),
                                                      "env.episode_length=4"]),
                                           ("ippo", ["env=predator_prey", "env.n_predators=2", "env.n_prey=3",
                                                     "env.area_size=20", "env.episode_length=4", "env.num_envs=4"])])
def test_hgat_critic_gae_with_one_call_per_state_equals_two_calls(name, env_args):
    """A 10-step batch of 3 worlds whose episodes end after steps 3 and 7 (predator-prey: or once every prey is
    caught; prey die in between): GAE on
    :func:`state_and_next_values` equals TorchRL's, which runs the critic on the transitions and their next states."""
    torch.manual_seed(0)
    cfg = parse_overrides([f"algo={name}", "model=hgat", *env_args, *(o for o in TINY if not o.startswith("env."))])
    algorithm = check_config(cfg)
    nets = algorithm.build_networks(cfg.env.make(num_envs=1))
    env = algorithm.make_env(nets, num_envs=3, seed=0)
    with torch.no_grad():
        batch = env.rollout(10, algorithm.collection_policy(nets, 0.0), break_when_any_done=False)
    resets = int(batch["next", "done"][:, :-1].sum())
    assert resets >= 6  # every world's episode ends after steps 3 and 7 (predator-prey: also when no prey is left)
    groups = list(nets)
    for g in groups:
        algorithm.make_loss(g, nets[g])
    fast = algorithm.process_batch(batch.clone(), groups)
    algorithm.estimators.clear()  # every group's GAE through its loss's value estimator
    slow = algorithm.process_batch(batch.clone(), groups)
    for g in groups:
        for key in ("advantage", "value_target"):
            torch.testing.assert_close(fast[g, key], slow[g, key], rtol=1e-5, atol=1e-5)
        rows = []  # the states the critic runs on, per call
        hook = nets[g].critic.register_forward_hook(lambda module, args, out: rows.append(out.batch_size.numel()))
        _, next_value = state_and_next_values(nets[g].critic, algorithm.losses[g].critic_network_params,
                                              batch.clone(), (g, "state_value"))
        hook.remove()
        assert rows == [30, 3 + resets]  # every state, then the next states of the last step and before a reset
        with torch.no_grad():
            direct = nets[g].critic(batch.get("next").clone())[g, "state_value"]
        torch.testing.assert_close(next_value, direct, rtol=1e-5, atol=1e-5)
