"""The Q-networks of ``model=NAME`` under the Q-learning algorithms (``hgat_vb``, ``dqn``, ``dgn``, ``iql``): each
writes ``(a, "action_value")`` ``[*, n_a, n_actions]``, so that any of them trains with any Q-learning loss.

- ``hgat``: :class:`~torchrl_hgat.modules.HGATQNet` (the paper's recurrent HGAT; any N; the entity states and masks);
- ``mlp``: :class:`FlatQNet`, a parameter-shared MLP on the flat observation (``algo=dqn``'s own is the same MLP,
  ReLU, always on the padded vector); built for one N;
- ``dgn``: :class:`DGNQNet`, DGN's relation convolutions over the communication graph on the padded vector;
  the communication mask is ``[n_a, n_a]``, so it runs at any N, its encoder's input (the padded vector) at one.
"""
from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.modules import QValueModule

from ..modules import HGATLayer, HGATQNet
from ..transforms import PaddedObservation, padded_size
from ._marl import agent_mlp, flat_obs, flat_obs_transforms, group_sizes

Q_MODELS = ("hgat", "mlp", "dgn")
"""The ``model=NAME`` values every Q-learning algorithm trains (besides ``auto``, its own)."""

DUELING_MODELS = ("hgat", "dgn")
"""The Q-networks whose last layer :class:`DuelingHead` can replace (the MLP's is inside TorchRL's ``MultiAgentMLP``)."""


class DuelingHead(nn.Module):
    """``features [*, H] -> Q [*, n_actions]`` with ``Q = V + A - mean_a A`` (Wang et al. 2016): ``V`` a Linear to one
    value, ``A`` a Linear to one advantage per action."""

    def __init__(self, hidden: int, n_actions: int) -> None:
        super().__init__()
        self.value, self.advantage = nn.Linear(hidden, 1), nn.Linear(hidden, n_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        advantage = self.advantage(features)
        return self.value(features) + advantage - advantage.mean(-1, keepdim=True)


class FlatQNet(TensorDictModule):
    """``(a, obs)`` ``[*, n_a, D]`` -> ``(a, "action_value")`` ``[*, n_a, n_actions]``: a shared decentralised
    ``MultiAgentMLP``; ``obs`` is ``"observation"`` or ``"padded_obs"`` (:func:`flat_obs`), ``"padded_obs"`` always
    with ``padded``."""

    def __init__(self, env, group: str, hidden: int, depth: int, activation: str = "tanh",
                 padded: bool = False) -> None:
        obs, size = ("padded_obs", padded_size(env, group)) if padded else flat_obs(env, group)
        n_agents, n_actions = group_sizes(env, group)
        super().__init__(agent_mlp(size, n_actions, n_agents, False, hidden, depth, activation), in_keys=[(group, obs)],
                         out_keys=[(group, "action_value")])
        self.group, self.n_actions = group, n_actions


def greedy_q(qnet: FlatQNet) -> TensorDictSequential:
    """``qnet -> QValueModule``: also writes the greedy ``(a, "action")`` and ``(a, "chosen_action_value")``
    ``[*, n_a, 1]`` (the value network TorchRL's Q losses evaluate on the next state; QMIX's mixer loss)."""
    a = qnet.group
    return TensorDictSequential(qnet, QValueModule(action_space="categorical", action_value_key=(a, "action_value"),
                                                   out_keys=[(a, "action"), (a, "action_value"),
                                                             (a, "chosen_action_value")]))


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


def make_q_network(name: str, env, group: str, model: dict, depth: int, activation: str = "relu",
                   dueling: bool = False) -> nn.Module:
    """The Q-network ``name`` (:data:`Q_MODELS`) of ``group``; ``model``: ``cfg.model.kwargs()`` (width, heads,
    attention, dtype, frame); ``depth``: the MLP's hidden layers (``mlp``) or the relation convolutions (``dgn``);
    ``activation``: the MLP's; ``dueling``: a :class:`DuelingHead` in place of the last Linear (``hgat``, ``dgn``)."""
    if name not in Q_MODELS:
        raise ValueError(f"Q-network must be one of {Q_MODELS}, got {name!r}")
    if dueling and name not in DUELING_MODELS:
        raise ValueError(f"a dueling head exists for the Q-networks {DUELING_MODELS}, not {name!r}")
    n_actions = group_sizes(env, group)[1]
    if name == "mlp":
        return FlatQNet(env, group, model["hidden"], depth, activation)
    if name == "hgat":
        net = HGATQNet.from_env(env, group=group, **model)
        if dueling:
            net.core.recurrent.head = DuelingHead(model["hidden"], n_actions)
        return net
    net = DGNQNet(group, padded_size(env, group), n_actions, model["hidden"], model["heads"], depth, model["attn_impl"])
    if dueling:
        net.q_head = DuelingHead(model["hidden"] * (depth + 1), n_actions)
    return net


def q_network_transforms(name: str, env, groups: list[str], normalize_states: bool) -> list:
    """What the Q-network ``name`` reads beyond the env's entries: nothing for ``hgat``, the flat observation for
    ``mlp`` (:func:`flat_obs_transforms`), the padded vector for ``dgn``."""
    if name == "mlp":
        return flat_obs_transforms(env, groups, normalize_states)
    if name == "dgn":
        return [PaddedObservation.from_env(env, groups, normalize_states)]
    return []
