"""Recurrent DQN loss of HGAT-VB (paper eq. 12–13), one agent group per loss."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives.utils import distance_loss

from ._agents import GroupLoss, td_target


class RecurrentDQNLoss(GroupLoss):
    """DQN per agent group, trained one step from the GRU state stored with each transition.

    For each agent i of ``group`` in a sampled transition (Q-values ``[*, n_a, n_actions]``):

    ``y_i = r_i + gamma · (1 − d_i) · max_a' Q'(o'_i, m'_i, a', h'_i)``  (eq. 13; with ``double_dqn`` the
    argmax comes from the online network), and ``loss_qvalue = mean_i (y_i − Q(o_i, m_i, a_i, h_i))²`` (eq. 12).

    The online network reads the transition's root entries (states, masks, ``(a, "hidden")`` = h); the target
    network reads its ``"next"`` entries (next states and masks, ``("next", a, "hidden")`` = h'). ``d_i`` is
    the root ``terminated`` flag expanded to the agents; where the group has an ``alive`` entry (prey), an
    agent dead at t contributes no loss and an agent that dies at t+1 is terminal for itself.
    The target parameters are updated by TorchRL's ``HardUpdate``/``SoftUpdate`` on this loss.

    Args:
        value_network: a TensorDictModule writing ``(group, "action_value")`` (e.g. :class:`HGATQNet`).
        group: the agent group; defaults to ``value_network.group``.
        gamma: discount factor (paper: 0.95).
        double_dqn: select the next action with the online network.
        loss_function: ``"l2"`` (paper), ``"l1"`` or ``"smooth_l1"``.

    Returns a TensorDict with ``loss_qvalue`` and the detached diagnostics ``q_value`` (mean chosen Q)
    and ``td_error`` (mean ``|y − Q|``).
    """

    @dataclass
    class _AcceptedKeys(GroupLoss._AcceptedKeys):
        """:class:`GroupLoss`'s keys and ``action_value``, the Q-values written by the value network,
        ``[*, n_a, n_actions]``."""

        action_value: NestedKey = "action_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    value_network: TensorDictModuleBase
    value_network_params: TensorDictParams
    target_value_network_params: TensorDictParams
    out_keys = ["loss_qvalue", "q_value", "td_error"]

    def __init__(self, value_network: TensorDictModuleBase, group: str | None = None, *, gamma: float = 0.95,
                 double_dqn: bool = False, loss_function: str = "l2") -> None:
        super().__init__({"value_network": value_network}, group if group is not None else value_network.group,
                         gamma, loss_function)
        self.double_dqn = bool(double_dqn)

    def _q_values(self, params, tensordict: TensorDictBase) -> torch.Tensor:
        return self._run("value_network", params, tensordict, self.tensor_keys.action_value)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        action = tensordict.get(keys.action)
        q = self._q_values(self.value_network_params, tensordict)
        chosen = q.gather(-1, action.unsqueeze(-1)).squeeze(-1)  # [*, n_a]

        next_td = tensordict.get("next")
        with torch.no_grad():
            next_q = self._q_values(self.target_value_network_params, next_td)
            if self.double_dqn:
                next_action = self._q_values(self.value_network_params.data, next_td).argmax(-1, keepdim=True)
                next_value = next_q.gather(-1, next_action).squeeze(-1)
            else:
                next_value = next_q.max(-1).values
            target, weight = td_target(tensordict, keys, self.gamma, next_value)

        loss = distance_loss(chosen, target, self.loss_function)
        denom = weight.sum().clamp_min(1.0)
        return TensorDict({
            "loss_qvalue": (loss * weight).sum() / denom,
            "q_value": (chosen.detach() * weight).sum() / denom,
            "td_error": ((target - chosen.detach()).abs() * weight).sum() / denom,
        }, batch_size=[])
