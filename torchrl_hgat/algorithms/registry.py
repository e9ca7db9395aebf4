"""``algo=NAME`` -> the algorithm class (and through it, its config dataclass)."""
from __future__ import annotations

ALGORITHMS: dict[str, type] = {}


def register(cls: type) -> type:
    """Class decorator: registers an :class:`~torchrl_hgat.algorithms.Algorithm` under the default ``name``
    of its ``config_class``, so that ``algo=NAME`` selects it in training, evaluation, tournament and CLI."""
    name = cls.config_class.__dataclass_fields__["name"].default
    if name in ALGORITHMS and ALGORITHMS[name].__qualname__ != cls.__qualname__:
        raise ValueError(f"algorithm name {name!r} is already registered by {ALGORITHMS[name].__name__}")
    ALGORITHMS[name] = cls
    return cls
