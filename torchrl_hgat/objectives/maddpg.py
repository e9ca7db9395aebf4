"""MADDPG-style loss for discrete actions (Gumbel-softmax), one agent group per loss: the training of the
paper's MADDPG and HAMA baselines."""
from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives.utils import distance_loss

from ._agents import GroupLoss, td_target


class MADDPGLoss(GroupLoss):
    """Centralised critic, decentralised actors, discrete actions through straight-through Gumbel-softmax.

    The actor writes logits ``(group, "logits")`` ``[*, n_a, n_actions]``; the critic reads every agent's
    action as a one-hot (or straight-through) tensor ``(group, "action_onehot")`` ``[*, n_a, n_actions]``
    besides its observations, and writes ``(group, "state_action_value")`` ``[*, n_a, 1]``: Q_i(x, a_1..a_n).
    For each agent i of a sampled transition:

    - critic target: ``y_i = r_i + gamma·(1 − d_i)·Q'_i(x', a'_1..a'_n)``, ``a'_j`` a hard Gumbel-softmax
      sample of the target actor on the next observations (MADDPG, Lowe et al. 2017);
    - ``loss_critic = mean_i distance(Q_i(x, a_1..a_n), y_i)`` on the replayed actions;
    - ``loss_actor = − mean_i Q_i(x, â_1..â_n)`` with ``â_j`` hard Gumbel-softmax samples of the current
      actors (straight-through gradients), every agent's action from its current policy at once, as
      BenchMARL's MADDPG does; the critic's parameters take no gradient from it;
    - ``loss_logits = logit_reg · mean(logits²)``, the logit regulariser of the MADDPG reference code.

    Dead agents (``alive``) and per-agent termination are handled as in the other losses of this package;
    targets are updated by ``SoftUpdate(loss, tau)``.

    Args:
        actor: writes ``(group, "logits")``; critic: reads ``(group, "action_onehot")``, writes
        ``(group, "state_action_value")``; group defaults to ``actor.group``; ``gamma``; ``loss_function``
        (``"l2"``, ``"l1"``, ``"smooth_l1"``); ``tau_gumbel`` (Gumbel-softmax temperature); ``logit_reg``.
    """

    @dataclass
    class _AcceptedKeys(GroupLoss._AcceptedKeys):
        """:class:`GroupLoss`'s keys and those of the networks.

        Attributes:
            logits: the actor's logits, ``[*, n_a, n_actions]``.
            action_onehot: the joint action the critic reads, ``[*, n_a, n_actions]``.
            state_action_value: the critic's Q_i, ``[*, n_a, 1]``.
        """

        logits: NestedKey = "logits"
        action_onehot: NestedKey = "action_onehot"
        state_action_value: NestedKey = "state_action_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    actor_network: TensorDictModuleBase
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    critic_network: TensorDictModuleBase
    critic_network_params: TensorDictParams
    target_critic_network_params: TensorDictParams
    out_keys = ["loss_actor", "loss_critic", "loss_logits", "q_value", "td_error"]

    def __init__(self, actor: TensorDictModuleBase, critic: TensorDictModuleBase, group: str | None = None, *,
                 gamma: float = 0.95, loss_function: str = "l2", tau_gumbel: float = 1.0,
                 logit_reg: float = 1e-3) -> None:
        if not tau_gumbel > 0:
            raise ValueError(f"tau_gumbel must be > 0, got {tau_gumbel!r}")
        super().__init__({"actor_network": actor, "critic_network": critic},
                         group if group is not None else actor.group, gamma, loss_function)
        self.tau_gumbel, self.logit_reg = float(tau_gumbel), float(logit_reg)

    def network_keys(self) -> list:
        """The entries the networks read but ``action_onehot``, which the loss writes for the critic."""
        return [k for k in super().network_keys() if k != self.tensor_keys.action_onehot]

    def _logits(self, params, td: TensorDictBase) -> torch.Tensor:
        return self._run("actor_network", params, td, self.tensor_keys.logits)

    def _q(self, params, td: TensorDictBase, action_onehot: torch.Tensor) -> torch.Tensor:
        td = td.select(*self.critic_network_in_keys, strict=False)
        td.set(self.tensor_keys.action_onehot, action_onehot)
        with params.to_module(self.critic_network):
            self.critic_network(td)
        return td.get(self.tensor_keys.state_action_value).squeeze(-1)  # [*, n_a]

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        logits = self._logits(self.actor_network_params, tensordict)
        n_actions = logits.shape[-1]
        taken = F.one_hot(tensordict.get(keys.action), n_actions).to(logits.dtype)
        q_taken = self._q(self.critic_network_params, tensordict, taken)

        next_td = tensordict.get("next")
        with torch.no_grad():
            next_logits = self._logits(self.target_actor_network_params, next_td)
            next_action = F.gumbel_softmax(next_logits, tau=self.tau_gumbel, hard=True)
            next_value = self._q(self.target_critic_network_params, next_td, next_action)
            target, weight = td_target(tensordict, keys, self.gamma, next_value)
        live = weight > 0
        denom = weight.sum().clamp_min(1.0)

        def mean(x: torch.Tensor) -> torch.Tensor:
            return torch.where(live, x, torch.zeros_like(x)).sum() / denom

        sampled = F.gumbel_softmax(logits, tau=self.tau_gumbel, hard=True)  # straight-through
        q_policy = self._q(self.critic_network_params.detach(), tensordict, sampled)
        return TensorDict({
            "loss_actor": -mean(q_policy),
            "loss_critic": mean(distance_loss(q_taken, target, self.loss_function)),
            "loss_logits": self.logit_reg * mean(logits.pow(2).mean(-1)),
            "q_value": mean(q_taken.detach()),
            "td_error": mean((target - q_taken.detach()).abs()),
        }, batch_size=[])
