"""An algorithm's own training defaults (``training_defaults`` of its config class): HGAT-VB's recipe."""
from dataclasses import dataclass
from typing import ClassVar

import pytest

from torchrl_hgat.algorithms import register
from torchrl_hgat.config import option
from torchrl_hgat.algorithms.hgat_vb import HGATVB, HGATVBConfig
from torchrl_hgat.config import Config, describe, parse_overrides, training_defaults
from torchrl_hgat.config.training import TrainingConfig


def test_the_default_config_trains_hgat_vb_at_its_recipe():
    cfg = Config()
    assert (cfg.algo.name, cfg.training.lr, cfg.training.updates_per_batch) == ("hgat_vb", 3e-3, 128)
    assert cfg.algo.target_update_interval == 200
    assert to_tuple(parse_overrides([]).training) == to_tuple(cfg.training)
    # the other training fields keep TrainingConfig's defaults
    base = TrainingConfig()
    assert all(getattr(cfg.training, k) == getattr(base, k) for k in vars(base) if k not in ("lr", "updates_per_batch"))


def to_tuple(training):
    return tuple(sorted(vars(training).items()))


def test_another_algorithm_takes_the_recipe_back_and_explicit_items_win_in_any_order():
    dqn = parse_overrides(["algo=dqn"])
    assert (dqn.training.lr, dqn.training.updates_per_batch, dqn.algo.target_update_interval) == (1e-3, 32, 5)
    for items in (["algo=dqn", "training.lr=0.01"], ["training.lr=0.01", "algo=dqn"]):
        assert parse_overrides(items).training.lr == 0.01
    assert parse_overrides(["training.updates_per_batch=7"]).training.updates_per_batch == 7
    # back to HGAT-VB from a DQN base: its recipe again
    again = parse_overrides(["algo=hgat_vb"], base=dqn)
    assert (again.training.lr, again.training.updates_per_batch) == (3e-3, 128)
    # a base of the same algorithm keeps its values
    assert parse_overrides(["algo=dqn"], base=parse_overrides(["algo=dqn", "training.lr=0.5"])).training.lr == 0.5


def test_config_of_another_algorithm_gets_its_own_defaults_and_a_stored_training_is_kept():
    from torchrl_hgat.config import algo_configs, from_dict, to_dict

    assert Config(algo=algo_configs()["dqn"]()).training.lr == 1e-3
    stored = to_dict(parse_overrides(["algo=dqn"]))
    stored["algo"]["name"] = "hgat_vb"
    stored["algo"] = {k: v for k, v in stored["algo"].items() if k in HGATVBConfig.__dataclass_fields__}
    loaded = from_dict(stored)  # an old HGAT-VB checkpoint's config keeps its lr and updates
    assert (loaded.training.lr, loaded.training.updates_per_batch, loaded.algo.target_update_interval) == (1e-3, 32, 5)


def test_only_hgat_vb_sets_training_defaults_of_its_own():
    assert training_defaults(HGATVBConfig) == {"lr": 3e-3, "updates_per_batch": 128}
    assert training_defaults(type(parse_overrides(["algo=dqn"]).algo)) == {}


def test_help_names_the_algorithms_training_defaults():
    text = describe()
    section = text[text.index("[algo] HGATVBConfig"):]
    assert section.splitlines()[1] == "  its training defaults: training.lr=0.003 training.updates_per_batch=128"
    assert "algo.target_update_interval = 200" in section.split("\n[")[0]
    training = text[text.index("[training] TrainingConfig"):].split("\n[")[0]  # the field default, then HGAT-VB's
    assert "  training.lr = 0.001 (algo=hgat_vb: 0.003)  — " in training
    assert "  training.updates_per_batch = 32 (algo=hgat_vb: 128)  — " in training
    assert "  training.batch_size = 128  — " in training


def test_a_training_default_that_is_no_training_field_is_refused_at_registration():
    @dataclass
    class BadConfig(HGATVBConfig):
        training_defaults: ClassVar[dict] = {"learning_rate": 1.0}
        name: str = option("bad_defaults", "algorithm name")

    class Bad(HGATVB):
        config_class = BadConfig

    with pytest.raises(ValueError, match=r"BadConfig.training_defaults: \['learning_rate'\] are not training fields"):
        register(Bad)
