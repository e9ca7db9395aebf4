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

import torch
from tensordict.nn import TensorDictModuleBase
from torch import nn

from ..config import option
from ..modules import HGATLayer
from ..objectives import DGNLoss
from ..transforms import padded_size
from .dqn import DQN, DQNConfig
from .registry import register


@dataclass
class DGNConfig(DQNConfig):
    """DGN baseline: padded-vector encoder, two relation convolutions over the communication graph, Q-head."""

    name: str = option("dgn", "algorithm name (set with algo=NAME)")
    depth: int = option(2, "relation-convolution layers (DGN: 2)", min=1)
    relation_coef: float = option(0.0, "lambda of DGN's temporal relation regulariser (paper: 0.03; 0: off)", min=0)


class DGNQNet(TensorDictModuleBase):
    """``(a, "padded_obs")`` ``[*, n_a, D]`` and ``(a, "comm_mask", a)`` ``[*, n_a, n_a]`` ->
    ``(a, "action_value")`` ``[*, n_a, n_actions]``: ``h0 = ReLU(W x)``, ``h_k = conv_k(h_{k-1}, comm_mask)``,
    ``Q = W_q [h0, h1, ..., h_depth]``. An agent whose neighbours are all masked still hears itself
    (the env's self-loops), and an all-False row gives zeros from that layer, never NaN."""

    def __init__(self, group: str, n_inputs: int, n_actions: int, hidden: int, heads: int, depth: int,
                 attn_impl: str = "auto") -> None:
        super().__init__()
        self.group, self.n_actions = group, n_actions
        self.in_keys = [(group, "padded_obs"), (group, "comm_mask", group)]
        self.out_keys = [(group, "action_value")]
        self.encoder = nn.Sequential(nn.Linear(n_inputs, hidden), nn.ReLU())
        self.convs = nn.ModuleList(HGATLayer(hidden, {group: hidden}, hidden, heads, attn_impl) for _ in range(depth))
        self.q_head = nn.Linear(hidden * (depth + 1), n_actions)

    def _features(self, tensordict, return_weights: bool = False):
        """The encoder's and every layer's features ``[B, n_a, H]`` (B = all leading dims flattened), and
        with ``return_weights`` the last layer's attention ``[B, heads, n_a, n_a]``."""
        x, mask = (tensordict.get(k) for k in self.in_keys)
        h = self.encoder(x.reshape(-1, *x.shape[-2:]))
        mask = mask.reshape(-1, *mask.shape[-2:])
        features, weights = [h], None
        for i, conv in enumerate(self.convs):
            if return_weights and i == len(self.convs) - 1:
                h, weights = conv(h, {self.group: h}, {self.group: mask}, return_weights=True)
                weights = weights[self.group]
            else:
                h = conv(h, {self.group: h}, {self.group: mask})
            features.append(h)
        return features, weights

    def relation(self, tensordict) -> torch.Tensor:
        """The last relation layer's attention ``[B, heads, n_a, n_a]``: DGN's relation kernel G^kappa."""
        return self._features(tensordict, return_weights=True)[1]

    def forward(self, tensordict):
        features, _ = self._features(tensordict)
        q = self.q_head(torch.cat(features, -1))
        batch = tensordict.get(self.in_keys[0]).shape[:-2]
        tensordict.set(self.out_keys[0], q.reshape(*batch, *q.shape[-2:]))
        return tensordict


@register
class DGN(DQN):
    """DQN's policy, target updater and padded-vector env, on a :class:`DGNQNet` per group, with
    :class:`DGNLoss` (DQN's loss, plus the temporal relation regulariser when ``relation_coef > 0``)."""

    config_class = DGNConfig
    models = ("auto",)
    models_note = "its Q-network is DGN's own graph convolution on the padded vector"

    def make_network(self, env, group):
        n_actions = env.full_action_spec[(group, "action")].space.n
        m = self.cfg.model
        return DGNQNet(group, padded_size(env, group), n_actions, m.hidden, m.heads, self.config.depth, m.attn_impl)

    def make_loss(self, group, net):
        a = self.config
        return DGNLoss(net, group, gamma=a.gamma, double_dqn=a.double_dqn, loss_function=a.loss_function,
                       relation_coef=a.relation_coef)
