"""Per-agent termination and loss weights shared by the losses of this package."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.objectives.utils import ValueEstimators


LOSS_FUNCTIONS = ("l2", "l1", "smooth_l1")


def check_gamma(gamma) -> None:
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")


def check_loss_args(gamma, loss_function: str) -> None:
    """``ValueError`` naming a bad ``gamma`` (outside [0, 1]) or ``loss_function`` (not in LOSS_FUNCTIONS)."""
    if loss_function not in LOSS_FUNCTIONS:
        raise ValueError(f"loss_function must be one of {LOSS_FUNCTIONS}, got {loss_function!r}")
    check_gamma(gamma)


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


class TD0Target:
    """Mixin of the losses here: their TD(0) target (eq. 13/15, or the n-step target of
    :class:`AgentMultiStep`) is computed in ``forward``, so TorchRL's ``make_value_estimator`` accepts TD(0),
    the default, and may change ``gamma``; other estimators (TD(lambda), GAE, V-trace) do not apply."""

    default_value_estimator = ValueEstimators.TD0

    def make_value_estimator(self, value_type=None, **hyperparams):
        if value_type not in (None, ValueEstimators.TD0):
            raise NotImplementedError(f"{type(self).__name__} computes its own TD(0) target from the stored GRU states; "
                                      f"value_type {value_type} is not supported (use None or ValueEstimators.TD0)")
        unknown = set(hyperparams) - {"gamma"}
        if unknown:
            raise ValueError(f"make_value_estimator takes gamma only, got {sorted(unknown)}")
        if "gamma" in hyperparams:
            check_gamma(hyperparams["gamma"])
            self.gamma = float(hyperparams["gamma"])
        self.value_type = ValueEstimators.TD0
        return self

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        """No separate value estimator to forward keys to."""
