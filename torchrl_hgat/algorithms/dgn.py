"""DGN (Jiang et al., ICLR 2020), the paper's graph baseline (Sec. 6.1): an MLP encoder of each agent's
padded observation vector, two relation-convolution layers (multi-head dot-product attention over the
communication neighbours, self included), and a Q-head over the encoder's and both layers' outputs
concatenated; DQN targets and epsilon-greedy exploration with the same protocol as HGAT-VB.

Where it follows which source: the encoder (Linear + ReLU) and two stacked attention layers as in the
authors' PyTorch code (jiechuanjiang/pytorch_DGN, ``Starcraft/DGN/model.py``); multi-head attention with
each layer's heads concatenated and passed through a Linear + ReLU, and the Q-head on the concatenation of
all layers' features, as in the paper (Sec. 3.2; the authors' TensorFlow code). Not here: the PyTorch
code's soft target update (tau 0.96): targets are copied every ``target_update_interval``
updates as for HGAT-VB, so that every method of the comparison has the same DQN protocol. The temporal
relation regulariser is an option (``algo.relation_coef``, :class:`~torchrl_hgat.objectives.DGNLoss`), off by
default.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..config import option
from ..objectives import DGNLoss
from ._q import QLearning, QLearningConfig
from .registry import register


@dataclass
class DGNConfig(QLearningConfig):
    """DGN baseline: padded-vector encoder, two relation convolutions over the communication graph, Q-head."""

    name: str = option("dgn", "algorithm name (set with algo=NAME)")
    depth: int = option(2, "relation-convolution layers (DGN: 2)", min=1)
    relation_coef: float = option(0.0, "lambda of DGN's temporal relation regulariser (paper: 0.03; 0: off)", min=0)


@register
class DGN(QLearning):
    """Epsilon-greedy and ``HardUpdate`` as DQN and HGAT-VB, on a :class:`~torchrl_hgat.algorithms.q_networks.DGNQNet`
    per group (``model=auto|dgn``, with the padded vector), with :class:`DGNLoss` (DQN's loss, plus the temporal relation regulariser when
    ``relation_coef > 0``)."""

    config_class = DGNConfig
    own_model = "dgn"

    def check(self):
        super().check()
        if self.config.relation_coef and self.network != "dgn":
            raise ValueError(f"algo.relation_coef={self.config.relation_coef} regularises DGN's relation attention: "
                             f"it needs model=auto or dgn, got model={self.cfg.model.name}")

    def make_loss(self, group, net):
        a = self.config
        return DGNLoss(net, group, gamma=a.gamma, double_dqn=a.double_dqn, loss_function=a.loss_function,
                       relation_coef=a.relation_coef)
