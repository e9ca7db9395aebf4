"""Recurrent actor–critic loss of HGAT-AC (paper Sec. 5.3, eq. 14–17), one agent group per loss."""
from __future__ import annotations

from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase, TensorDictParams
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives.utils import distance_loss

from ._agents import GroupLoss, td_target


class HGATActorCriticLoss(GroupLoss):
    """Actor–critic per agent group, trained one step from the GRU states stored with each transition.

    The actor pi writes logits ``(group, "logits")`` and the critic Q writes ``(group, "action_value")``,
    both ``[*, n_a, n_actions]``; each keeps its own recurrent state (``(group, actor.hidden_key)`` = h^pi
    and ``(group, critic.hidden_key)`` = h^Q at the root of a transition, h'^pi and h'^Q under ``"next"``).
    For each agent i of ``group`` in a sampled transition:

    - critic target (eq. 15), with the *target* actor pi' and the *target* critic Q' on the next state:
      ``y_i = r_i + gamma · (1 − d_i) · Σ_a' pi'(a' | o'_i, m'_i, h'^pi_i) · Q'(o'_i, m'_i, a', h'^Q_i)``;
    - ``loss_critic = mean_i distance(Q(o_i, m_i, a_i, h^Q_i), y_i)`` (eq. 13 with this target);
    - baseline (eq. 17): ``b_i = Σ_a pi(a | o_i, m_i, h^pi_i) · Q(o_i, m_i, a, h^Q_i)``;
    - ``loss_actor = − mean_i Σ_a pi(a | o_i, m_i, h^pi_i) · (Q(o_i, m_i, a, h^Q_i) − b_i)`` with ``Q`` and ``b``
      detached: eq. 16 taken exactly as its expectation over a ~ pi of the *current* policy, whose gradient is
      the negative of eq. 16's. Its value is 0 by construction (b_i is pi's own mean of Q); only its gradient
      acts. The replayed action a_i is not used: off-policy, the sampled form ``log pi(a_i) · (Q(a_i) − b_i)``
      on actions drawn by old, mostly uniform policies is unbounded below and collapses pi (measured:
      entropy 0 within 6,400 frames), so it is not offered;
    - ``loss_entropy = − entropy_coef · mean_i H(pi(· | o_i, m_i, h^pi_i))`` (0 gives the paper's objective).

    With ``normalize_advantage`` (default) the actor term is divided by ``sigma``, the batch mean of the
    critic's spread over actions (``std_a Q(o_i, a)``, detached). This changes no agent's gradient direction,
    only the weight of the policy term against the entropy bonus: ``entropy_coef`` is then in units of the
    critic's action spread (the optimum is ``pi ∝ exp(Q / (entropy_coef · sigma))``) and means the same
    whatever the reward scale and however far the critic has learned.

    The actor losses send no gradient into the critic and the critic loss none into the actor.

    The online networks read the transition's root entries, the target networks its ``"next"`` entries.
    ``d_i`` is the root ``terminated`` flag expanded to the agents; where the group has an ``alive`` entry
    (prey), an agent dead at t contributes no loss and an agent that dies at t+1 is terminal for itself.
    Both target networks are updated by TorchRL's ``SoftUpdate(loss, tau=0.01)`` (or ``HardUpdate``); their
    parameters are ``target_actor_network_params`` and ``target_critic_network_params``.

    Args:
        actor: a TensorDictModule writing ``(group, "logits")`` (e.g. :class:`HGATActor`).
        critic: a TensorDictModule writing ``(group, "action_value")`` (e.g. :class:`HGATCritic`).
        group: the agent group; defaults to ``actor.group``.
        gamma: discount factor (paper: 0.95).
        loss_function: distance of the critic loss, ``"l2"`` (paper), ``"l1"`` or ``"smooth_l1"``.
        entropy_coef: weight of the entropy bonus (>= 0; 0 is the paper's eq. 16 alone).
        normalize_advantage: divide the actor term by the critic's mean action spread ``sigma`` (see above).

    Returns a TensorDict with ``loss_actor``, ``loss_critic``, ``loss_entropy`` and the detached diagnostics
    ``entropy`` (mean entropy of pi), ``policy_gap`` (mean ``max_a Q − b``: 0 when pi is greedy on Q),
    ``q_value`` (mean chosen Q) and ``td_error`` (mean ``|y − Q|``), all means over the live agents.
    """

    @dataclass
    class _AcceptedKeys(GroupLoss._AcceptedKeys):
        """:class:`GroupLoss`'s keys and those the networks write.

        Attributes:
            logits: the actor's logits, ``[*, n_a, n_actions]``.
            action_value: the critic's Q-values, ``[*, n_a, n_actions]``.
        """

        logits: NestedKey = "logits"
        action_value: NestedKey = "action_value"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    actor_network: TensorDictModuleBase
    actor_network_params: TensorDictParams
    target_actor_network_params: TensorDictParams
    critic_network: TensorDictModuleBase
    critic_network_params: TensorDictParams
    target_critic_network_params: TensorDictParams
    out_keys = ["loss_actor", "loss_critic", "loss_entropy", "entropy", "policy_gap", "q_value", "td_error"]

    def __init__(self, actor: TensorDictModuleBase, critic: TensorDictModuleBase, group: str | None = None, *,
                 gamma: float = 0.95, loss_function: str = "l2", entropy_coef: float = 0.0,
                 normalize_advantage: bool = False) -> None:
        if not entropy_coef >= 0.0:
            raise ValueError(f"entropy_coef must be >= 0, got {entropy_coef!r}")
        if group is None:
            group = getattr(actor, "group", None)
            if group is None:
                raise ValueError("group is needed when the actor has no `group` attribute")
        for name, net in (("actor", actor), ("critic", critic)):
            net_group = getattr(net, "group", None)
            if net_group is not None and net_group != group:
                raise ValueError(f"the {name} serves group {net_group!r}, the loss group {group!r}")
        super().__init__({"actor_network": actor, "critic_network": critic}, group, gamma, loss_function)
        self.entropy_coef, self.normalize_advantage = float(entropy_coef), bool(normalize_advantage)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        keys = self.tensor_keys
        action = tensordict.get(keys.action).unsqueeze(-1)  # [*, n_a, 1]
        logits = self._run("actor_network", self.actor_network_params, tensordict, keys.logits)
        q = self._run("critic_network", self.critic_network_params, tensordict, keys.action_value)
        chosen = q.gather(-1, action).squeeze(-1)  # [*, n_a]

        next_td = tensordict.get("next")
        with torch.no_grad():
            next_logits = self._run("actor_network", self.target_actor_network_params, next_td, keys.logits)
            next_q = self._run("critic_network", self.target_critic_network_params, next_td, keys.action_value)
            next_value = (torch.softmax(next_logits, dim=-1) * next_q).sum(-1)  # eq. 15
            target, weight = td_target(tensordict, keys, self.gamma, next_value)
        denom = weight.sum().clamp_min(1.0)

        live = weight > 0

        def mean(x: torch.Tensor) -> torch.Tensor:  # over the live agents; dead ones' values are never read
            return torch.where(live, x, torch.zeros_like(x)).sum() / denom

        log_pi = torch.log_softmax(logits, dim=-1)
        pi = log_pi.exp()
        q_detached = q.detach()
        baseline = (pi.detach() * q_detached).sum(-1, keepdim=True)  # eq. 17
        entropy = mean(-(pi * log_pi).sum(-1))
        policy_term = mean((pi * (q_detached - baseline)).sum(-1))  # eq. 16, exact over a ~ pi
        if self.normalize_advantage:
            policy_term = policy_term / mean(q_detached.std(-1)).clamp_min(1e-6)
        return TensorDict({
            "loss_actor": -policy_term,
            "loss_critic": mean(distance_loss(chosen, target, self.loss_function)),
            "loss_entropy": -self.entropy_coef * entropy,
            "entropy": entropy.detach(),
            "policy_gap": mean(q_detached.max(-1).values - baseline.squeeze(-1)),
            "q_value": mean(chosen.detach()),
            "td_error": mean((target - chosen.detach()).abs()),
        }, batch_size=[])
