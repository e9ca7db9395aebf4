"""Configuration: one dataclass per component, combined into :class:`Config` and overridden by ``key=value``.

Components (one file each): ``env`` (:mod:`.env`), ``model`` (:mod:`.model`), ``training`` (:mod:`.training`),
``collector`` (:mod:`.collector`);
each algorithm's config dataclass lives in its own file beside the algorithm (``torchrl_hgat/algorithms/``)
and is found through :data:`ALGO_CONFIGS`, which :func:`torchrl_hgat.algorithms.register` fills: this package
imports no algorithm and no env (it reaches the envs by ``"module:name"`` paths, :mod:`.env`). ``env=NAME`` and
``algo=NAME`` pick the variant, ``model=NAME`` the network (``model.name``: :data:`~.model.MODELS`) and
``critic_model=NAME`` the critic's where the algorithm has one (``model.critic``: :data:`~.model.CRITIC_MODELS`); every other
override is ``component.field=value`` (e.g. ``env.n_uavs=30 training.total_frames=200000 model.dtype=bf16``).
Each field's help text is in its ``metadata["help"]``; ``torchrl-hgat train --help`` prints them all.
"""
from __future__ import annotations

import copy
import dataclasses
import importlib.util
import math
import sys
from dataclasses import dataclass, field
from typing import Any, get_type_hints

from ._field import option
from .collector import CollectorConfig
from .env import ENVS, UAVReconConfig
from .model import CRITIC_MODELS, MODELS, ModelConfig
from .training import TrainingConfig

__all__ = ["ALGO_CONFIGS", "CRITIC_MODELS", "Config", "ConfigError", "MODELS", "SECTIONS", "algo_configs", "check", "check_extras", "check_once", "last_wins", "installed", "option", "parse_overrides", "describe", "to_dict",
           "from_dict", "training_defaults"]

#: the components of a :class:`Config`, in order
SECTIONS = ("env", "algo", "model", "training", "collector")


class ConfigError(ValueError):
    """A bad configuration key or value; the message names it and what is allowed."""


#: ``{algo name: config dataclass}`` of every registered algorithm, filled by :func:`torchrl_hgat.algorithms.register`
ALGO_CONFIGS: dict[str, type] = {}
#: the package whose import registers the built-in algorithms, imported by this name (the algorithms import this
#: package, which imports none of them)
ALGORITHMS_PACKAGE = "torchrl_hgat.algorithms"


def algo_configs() -> dict[str, type]:
    """:data:`ALGO_CONFIGS`, the built-in algorithms registered (on first use)."""
    importlib.import_module(ALGORITHMS_PACKAGE)
    return ALGO_CONFIGS


def _default_algo():
    return algo_configs()["hgat_vb"]()


@dataclass
class Config:
    """A whole run: the env, the algorithm, the network, the training schedule and the collection backend."""

    env: Any = field(default_factory=UAVReconConfig)
    algo: Any = field(default_factory=_default_algo)
    model: ModelConfig = field(default_factory=ModelConfig)
    #: None: :class:`TrainingConfig`'s defaults with the algorithm's own (:func:`training_defaults`)
    training: TrainingConfig | None = None
    collector: CollectorConfig = field(default_factory=CollectorConfig)

    def __post_init__(self) -> None:
        if self.training is None:
            self.training = TrainingConfig(**training_defaults(type(self.algo)))


def training_defaults(algo_config: type) -> dict[str, Any]:
    """The ``training.*`` values that an algorithm's config class sets over :class:`TrainingConfig`'s defaults (its
    class attribute ``training_defaults``; most have none): ``{"lr": 3e-3, ...}``."""
    return dict(getattr(algo_config, "training_defaults", {}))


def _switch_training_defaults(training: TrainingConfig, old: type, new: type) -> None:
    """On ``algo=NAME``: the fields of ``old``'s training defaults back to :class:`TrainingConfig`'s, then ``new``'s."""
    base = TrainingConfig()
    for name in training_defaults(old):
        setattr(training, name, getattr(base, name))
    for name, value in training_defaults(new).items():
        setattr(training, name, value)


def _coerce(text: str, typ, key: str):
    """Parse ``text`` as type ``typ`` (bool, int, float, str or an optional of them) for ``key``."""
    optional = getattr(typ, "__args__", None) and type(None) in typ.__args__
    if optional:
        if text.lower() in ("none", "null"):
            return None
        typ = next(t for t in typ.__args__ if t is not type(None))
    if typ is bool:
        if text.lower() in ("true", "1", "yes"):
            return True
        if text.lower() in ("false", "0", "no"):
            return False
        raise ConfigError(f"{key} must be true or false, got {text!r}")
    try:
        if typ is int:
            return int(float(text)) if float(text).is_integer() else int(text)
        if typ is float:
            return float(text)
    except ValueError:
        raise ConfigError(f"{key} must be {'an int' if typ is int else 'a float'}, got {text!r}") from None
    return text


def check(cfg: Config) -> None:
    """Raise :class:`ConfigError` naming the full key of any value outside its field's ``choices``, ``min`` or
    ``max`` (inclusive) or ``gt`` (exclusive) bound, any non-finite float (``nan``, ``inf``) and any empty string but
    where the field allows one (``empty_ok``)."""
    for name in SECTIONS:
        component = getattr(cfg, name)
        for f in dataclasses.fields(component):
            value, meta = getattr(component, f.name), f.metadata
            if isinstance(value, float) and not math.isfinite(value):
                raise ConfigError(f"{name}.{f.name} must be a finite number, got {value!r}")
            if isinstance(value, str) and not value.strip() and not meta.get("empty_ok"):
                raise ConfigError(f"{name}.{f.name} must not be empty")
            if meta.get("choices") and value not in meta["choices"]:
                raise ConfigError(f"{name}.{f.name} must be one of {tuple(meta['choices'])}, got {value!r}")
            if "min" in meta and value < meta["min"]:
                raise ConfigError(f"{name}.{f.name} must be >= {meta['min']}, got {value!r}")
            if "max" in meta and value > meta["max"]:
                raise ConfigError(f"{name}.{f.name} must be <= {meta['max']}, got {value!r}")
            if "gt" in meta and not value > meta["gt"]:
                raise ConfigError(f"{name}.{f.name} must be > {meta['gt']}, got {value!r}")


#: (section, field, value) -> (module, extra): a choice that needs an optional extra installed
EXTRAS = {("env", "name", "vmas"): ("vmas", "vmas"), ("training", "logger", "wandb"): ("wandb", "wandb"),
          ("training", "logger", "tensorboard"): ("tensorboard", "tensorboard")}


def installed(module: str) -> bool:
    """Whether ``module`` can be imported (without importing it)."""
    if module in sys.modules:
        return sys.modules[module] is not None
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def check_extras(cfg: Config) -> None:
    """Raise :class:`ConfigError` naming the extra to install for a choice whose optional package is missing."""
    for (section, name, value), (module, extra) in EXTRAS.items():
        if getattr(getattr(cfg, section), name, None) == value and not installed(module):
            key = section if name == "name" else f"{section}.{name}"
            raise ConfigError(f'{key}={value} needs {module}, an optional extra: pip install -e ".[{extra}]"')


def check_once(items: list[str], given: list[str] | None = None) -> None:
    """Refuse a key that ``items`` (``key=value``) give twice, in one :class:`ConfigError` line naming it and the
    items as the user wrote them (``given``, item for item: e.g. before the CLI's ``resume=`` became
    ``training.resume=``)."""
    given = items if given is None else given
    seen: dict[str, int] = {}
    for i, item in enumerate(items):
        key = item.partition("=")[0].strip()
        if key in seen:
            raise ConfigError(f"{key} is given twice ({given[seen[key]]}, {given[i]}): give each key once")
        seen[key] = i


def last_wins(items) -> list[str]:
    """``items`` (``key=value``) less each one that a later item of its key replaces: the config
    :func:`parse_overrides` makes of them, as a list that gives each key once (what a recipe of layered items
    hands to ``torchrl-hgat train``)."""
    keys = [item.partition("=")[0].strip() for item in items]
    return [item for i, item in enumerate(items) if keys[i] not in keys[i + 1:]]


def parse_overrides(overrides: list[str], base: Config | None = None, once: bool = False) -> Config:
    """A :class:`Config` from ``base`` (defaults when None) and ``["env=predator_prey", "model.hidden=64", ...]``.

    ``algo=NAME`` also sets that algorithm's training defaults (:func:`training_defaults`) and takes back the previous
    algorithm's; ``training.*`` items, applied after every variant switch, override them. A key given twice: the
    last item wins, or with ``once`` (a list the user gave) a :class:`ConfigError` (:func:`check_once`).

    Raises :class:`ConfigError` naming any unknown key, malformed item or bad value.
    """
    if once:
        check_once(list(overrides))
    cfg = copy.deepcopy(base) if base is not None else Config()
    pairs = []
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"override {item!r} is not of the form key=value")
        key, value = item.split("=", 1)
        pairs.append((key.strip(), value.strip()))
    for key, value in pairs:  # variant switches first, so that their fields can be set after them
        if key == "env":
            if value not in ENVS:
                raise ConfigError(f"env must be one of {tuple(ENVS)}, got {value!r}")
            if type(cfg.env) is not ENVS[value]:
                cfg.env = ENVS[value]()
        elif key == "algo":
            algos = algo_configs()
            if value not in algos:
                raise ConfigError(f"algo must be one of {tuple(algos)}, got {value!r}")
            if type(cfg.algo) is not algos[value]:
                _switch_training_defaults(cfg.training, type(cfg.algo), algos[value])
                cfg.algo = algos[value]()
        elif key == "model":
            if value not in MODELS:
                raise ConfigError(f"model must be one of {MODELS}, got {value!r}")
            cfg.model.name = value
        elif key == "critic_model":
            if value not in CRITIC_MODELS:
                raise ConfigError(f"critic_model must be one of {CRITIC_MODELS}, got {value!r}")
            cfg.model.critic = value
    for key, value in pairs:
        if key in ("env", "algo", "model", "critic_model"):
            continue
        if key.count(".") != 1:
            raise ConfigError(f"unknown config key {key!r}: use component.field with component in {SECTIONS}")
        section, name = key.split(".")
        if section not in SECTIONS:
            raise ConfigError(f"unknown config section {section!r} in {key!r}: allowed "
                              + ", ".join(map(repr, SECTIONS)))
        component = getattr(cfg, section)
        if name == "name" and section in ("env", "algo", "model"):
            raise ConfigError(f"{key} cannot be set: choose the variant with {section}=NAME")
        if section == "model" and name == "critic":
            raise ConfigError(f"{key} cannot be set: choose the critic with critic_model=NAME")
        hints = get_type_hints(type(component))
        if name not in hints:
            allowed = ", ".join(f.name for f in dataclasses.fields(component))
            raise ConfigError(f"unknown config key {key!r} for {type(component).__name__}; allowed: {allowed}")
        setattr(component, name, _coerce(value, hints[name], key))
    check(cfg)
    check_extras(cfg)
    return cfg


def to_dict(cfg: Config) -> dict:
    """Plain dict of the config, with the variant names under ``env.name`` / ``algo.name`` / ``model.name``."""
    return {name: dataclasses.asdict(getattr(cfg, name)) for name in SECTIONS}


def from_dict(data: dict) -> Config:
    """Inverse of :func:`to_dict`; a dict without a ``collector`` section (older checkpoints) gets its defaults."""
    env = ENVS[data["env"]["name"]](**data["env"])
    algo = algo_configs()[data["algo"]["name"]](**data["algo"])
    # stored before model.frame / model.name / model.critic existed: the absolute frame, the algorithm's own networks
    model = {"frame": "absolute", "name": "auto", "critic": "auto", **data["model"]}
    return Config(env=env, algo=algo, model=ModelConfig(**model), training=TrainingConfig(**data["training"]),
                  collector=CollectorConfig(**data.get("collector", {})))


def describe() -> str:
    """Every component's fields with type, default and help, for ``--help``."""
    algos = algo_configs()
    lines = ["Variants: env=" + "|".join(ENVS) + "   algo=" + "|".join(algos) + "   model=" + "|".join(MODELS)
             + "   critic_model=" + "|".join(CRITIC_MODELS)
             + " (auto: the algorithm's own network; which algorithm takes which: docs/training.md)"]
    sections = [("env", cls) for cls in ENVS.values()] + [("algo", cls) for cls in algos.values()]
    sections += [("model", ModelConfig), ("training", TrainingConfig), ("collector", CollectorConfig)]
    own = {}  # training field -> "algo=NAME: value" of each algorithm that sets its own default
    for name, cls in algos.items():
        for key, value in training_defaults(cls).items():
            own.setdefault(key, []).append(f"algo={name}: {value!r}")
    for section, cls in sections:
        lines.append(f"\n[{section}] {cls.__name__}: {cls.__doc__.strip().splitlines()[0]}")
        if section == "algo" and training_defaults(cls):
            lines.append("  its training defaults: " + " ".join(f"training.{k}={v!r}"
                                                                 for k, v in training_defaults(cls).items()))
        for f in dataclasses.fields(cls):
            if f.name == "name" or (section == "model" and f.name == "critic"):  # set with model= / critic_model=
                continue
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            others = f" ({', '.join(own[f.name])})" if section == "training" and f.name in own else ""
            lines.append(f"  {section}.{f.name} = {default!r}{others}  — {f.metadata.get('help', '')}")
    return "\n".join(lines)
