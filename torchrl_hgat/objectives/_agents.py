"""Per-agent termination and loss weights shared by the losses of this package."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase


def td_target(tensordict: TensorDictBase, keys, gamma: float, next_value: torch.Tensor):
    """``(target, weight)``, both ``[*, n_a]``: ``y = r + gamma·(1 − d)·next_value`` and the agents' loss weights.

    ``d`` is the root ``("next", terminated)`` flag expanded to the agents. Where the group has an
    ``alive`` entry, an agent dead at t has weight 0 and an agent that dies at t+1 is terminal for itself.
    Where ``("next", keys.discount)`` is present (n-step transitions of :class:`AgentMultiStep`), it replaces
    ``gamma·(1 − d)``.
    """
    next_td = tensordict.get("next")
    reward = next_td.get(keys.reward).squeeze(-1)
    weight = torch.ones_like(reward)
    alive = tensordict.get(keys.alive, None)
    if alive is not None:
        weight = alive.to(reward.dtype)
    discount = next_td.get(keys.discount, None)
    if discount is not None:
        return reward + discount.squeeze(-1).to(reward.dtype) * next_value, weight
    done = next_td.get(keys.terminated).expand_as(reward).clone()
    if alive is not None:
        done |= ~next_td.get(keys.alive)
    return reward + gamma * (~done).to(reward.dtype) * next_value, weight
