"""HGAT-VB (paper Sec. 5.2): a recurrent HGAT Q-network per agent group, DQN targets (eq. 12–13), a hard
target copy every few updates, epsilon-greedy exploration (eq. 11).

Its defaults are issue 20's recipe (docs/results.md, "HGAT-VB's recipe"): the paper's replay ratio (128 updates per
3,200-frame batch, 4 per 100 timeslots), lr 3e-3 and a target copy every 200 updates. :data:`FIRST_RECIPE` holds
the settings it had before, which the results committed before the recipe were trained with."""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from ..config import option
from ._q import QLearning, QLearningConfig
from .registry import register


@dataclass
class HGATVBConfig(QLearningConfig):
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    #: the recipe's training settings (:func:`~torchrl_hgat.config.training_defaults`)
    training_defaults: ClassVar[dict] = {"lr": 3e-3, "updates_per_batch": 128}
    name: str = option("hgat_vb", "algorithm name (set with algo=NAME)")
    target_update_interval: int = option(200, "copy the online network to the target every this many updates "
                                              "(paper: 5)")


#: HGAT-VB's settings before the recipe: the paper's lr and target copy, 32 updates per 3,200-frame batch (a quarter
#: of the paper's replay ratio); what rebuilds a figure committed before the recipe, set before that run's own items
FIRST_RECIPE = ("training.lr=1e-3", "training.updates_per_batch=32", "algo.target_update_interval=5")


def first_recipe(algo: str) -> tuple[str, ...]:
    """:data:`FIRST_RECIPE` for a run of ``algo`` among other algorithms' at the same settings: its training items,
    and its target copy where ``algo`` is ``hgat_vb`` (the others have their own intervals, or no target)."""
    return tuple(o for o in FIRST_RECIPE if o.startswith("training.") or algo == "hgat_vb")


@register
class HGATVB(QLearning):
    """Per group: :class:`~torchrl_hgat.modules.HGATQNet` (``model=auto|hgat``) -> ``QValueModule`` -> ``EGreedyModule``; :class:`RecurrentDQNLoss`;
    ``HardUpdate`` every ``target_update_interval`` updates."""

    config_class = HGATVBConfig
    bf16 = True  # of model=auto
    egocentric = True
    own_model = "hgat"
