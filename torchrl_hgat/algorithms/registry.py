"""``algo=NAME`` -> the algorithm class; its config dataclass goes to :data:`torchrl_hgat.config.ALGO_CONFIGS`."""
from __future__ import annotations

import dataclasses

from ..config import ALGO_CONFIGS, training_defaults
from ..config.training import TrainingConfig

ALGORITHMS: dict[str, type] = {}


def register(cls: type) -> type:
    """Class decorator: registers an :class:`~torchrl_hgat.algorithms.Algorithm` under the default ``name``
    of its ``config_class``, so that ``algo=NAME`` selects it in training, evaluation, tournament and CLI (and the
    config parses its fields). Raises ``ValueError`` for a ``training_defaults`` key that is no training field."""
    name = cls.config_class.__dataclass_fields__["name"].default
    unknown = set(training_defaults(cls.config_class)) - {f.name for f in dataclasses.fields(TrainingConfig)}
    if unknown:
        raise ValueError(f"{cls.config_class.__name__}.training_defaults: {sorted(unknown)} are not training fields")
    if name in ALGORITHMS and ALGORITHMS[name].__qualname__ != cls.__qualname__:
        raise ValueError(f"algorithm name {name!r} is already registered by {ALGORITHMS[name].__name__}")
    ALGORITHMS[name] = cls
    ALGO_CONFIGS[name] = cls.config_class
    return cls
