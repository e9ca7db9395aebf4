"""The two aliases BenchMARL 1.5.2 needs on torchrl 0.15, applied once when :mod:`torchrl_hgat.benchmarl` is imported.

BenchMARL 1.5.2 (the latest release) pins ``torchrl>=0.10,<0.12``; this package pins ``torchrl>=0.15,<0.16``.
Installed without its pins (``pip install --no-deps benchmarl==1.5.2``, docs/benchmarl.md), it needs exactly:

1. ``torchrl.collectors.SyncDataCollector``. In torchrl 0.11 and 0.12 it is a deprecated subclass of
   ``Collector`` that adds nothing (``class SyncDataCollector(Collector, metaclass=_LegacyCollectorMeta)``);
   torchrl 0.14 removed it, and ``benchmarl/experiment/experiment.py`` imports it, so ``import benchmarl``
   fails. Alias: ``torchrl.collectors.SyncDataCollector = Collector``, set only where the name is missing.
   Waits on a BenchMARL release that imports ``Collector`` (1.5.2 imports ``SyncDataCollector``).
2. ``QValueModule(strict_shape=...)``. torchrl 0.12 added the action-shape check with default ``None`` (no
   check); torchrl 0.14 made ``True`` the default. BenchMARL's IQL, VDN and QMIX give ``QValueModule`` a
   group's action leaf spec ``[n_agents]`` without its ``[n_agents]`` batch shape, so the check counts the
   agent dimension twice and fails at set-up ("Action shape [10, 4] does not match expected shape
   [10, 4, 4]"). Alias: in ``benchmarl.algorithms.iql``, ``vdn`` and ``qmix`` the name ``QValueModule`` is
   :class:`LenientQValueModule`, ``strict_shape=False`` by default, which is torchrl 0.11's and 0.12's
   behaviour. Waits on a BenchMARL release passing ``strict_shape=False`` or a batched spec (1.5.2 does not).

Nothing else is changed; :func:`apply` is idempotent and returns what it aliased.
"""
from __future__ import annotations

import importlib

import torchrl.collectors
from torchrl.modules import QValueModule

QVALUE_MODULES = ("benchmarl.algorithms.iql", "benchmarl.algorithms.vdn", "benchmarl.algorithms.qmix")


class LenientQValueModule(QValueModule):
    """torchrl's ``QValueModule`` with ``strict_shape=False`` by default (torchrl 0.11's and 0.12's behaviour)."""

    def __init__(self, *args, strict_shape: bool | str | None = False, **kwargs) -> None:
        super().__init__(*args, strict_shape=strict_shape, **kwargs)


def alias_sync_data_collector() -> bool:
    """Set ``torchrl.collectors.SyncDataCollector = Collector`` where torchrl lacks it; True if it was set."""
    if hasattr(torchrl.collectors, "SyncDataCollector"):
        return False
    torchrl.collectors.SyncDataCollector = torchrl.collectors.Collector
    return True


def lenient_q_value_modules() -> list[str]:
    """Put :class:`LenientQValueModule` in BenchMARL's IQL, VDN and QMIX modules; the modules changed."""
    changed = []
    for name in QVALUE_MODULES:
        module = importlib.import_module(name)
        if module.QValueModule is QValueModule:
            module.QValueModule = LenientQValueModule
            changed.append(name)
    return changed


def apply() -> dict:
    """Both aliases (the first before BenchMARL is imported): ``{"SyncDataCollector": bool, "QValueModule": [...]}``."""
    collector = alias_sync_data_collector()
    return {"SyncDataCollector": collector, "QValueModule": lenient_q_value_modules()}
