"""Algorithms as plug-ins: one file per algorithm, each an :class:`Algorithm` with its config dataclass.

Every module of this package is imported here, and each registers its algorithm with :func:`register`;
``algo=NAME`` then picks it (:func:`get_algorithm`). An algorithm defined outside the package registers the
same way, once its module is imported.
"""
from __future__ import annotations

import importlib
import pkgutil

from .base import Algorithm
from .registry import ALGORITHMS, register

for _module in pkgutil.iter_modules(__path__):
    if _module.name not in ("base", "registry"):
        importlib.import_module(f"{__name__}.{_module.name}")


def get_algorithm(cfg) -> Algorithm:
    """The registered algorithm of ``cfg.algo.name``, built for the run ``cfg``."""
    name = cfg.algo.name
    if name not in ALGORITHMS:
        raise ValueError(f"algo must be one of {tuple(ALGORITHMS)}, got {name!r}")
    return ALGORITHMS[name](cfg)


__all__ = ["ALGORITHMS", "Algorithm", "get_algorithm", "register"]
