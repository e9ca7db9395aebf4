"""What the per-group losses of this package share: argument checks, per-agent termination and loss weights in
the TD(0) target, and their base class :class:`GroupLoss`."""
from __future__ import annotations

from dataclasses import dataclass, fields

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule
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


class GroupLoss(TD0Target, LossModule):
    """The base of the per-group losses here: networks of one agent group, each with a target copy (TorchRL's
    ``<name>_params`` and ``target_<name>_params``; the entries it reads in ``<name>_in_keys``), and the keys of a
    transition, prefixed with the group.

    A subclass passes its networks by attribute name (``{"value_network": net}``) and extends ``_AcceptedKeys``
    with the keys its networks write (and sets ``default_keys`` to it).
    """

    @dataclass
    class _AcceptedKeys:
        """Keys of the loss (``set_keys``); the constructor prefixes the group to every key but ``terminated``.

        Attributes:
            action: the actions taken, int64 ``[*, n_a]``.
            reward: the rewards, read under ``"next"``, ``[*, n_a, 1]``.
            alive: which agents are present, bool ``[*, n_a]``; optional.
            discount: the factor on the bootstrapped next value, read under ``"next"``, ``[*, n_a, 1]``;
                optional (written by :class:`AgentMultiStep`); where absent, ``gamma · (1 − terminated)``.
            terminated: the root termination flag, read under ``"next"``, ``[*, 1]``.
        """

        action: NestedKey = "action"
        reward: NestedKey = "reward"
        alive: NestedKey = "alive"
        discount: NestedKey = "discount"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys

    def __init__(self, networks: dict[str, TensorDictModuleBase], group: str, gamma: float,
                 loss_function: str) -> None:
        check_loss_args(gamma, loss_function)
        super().__init__()
        self.group, self.gamma, self.loss_function = group, float(gamma), loss_function
        self.network_names = tuple(networks)
        for name, net in networks.items():
            setattr(self, f"{name}_in_keys", list(net.in_keys))
            self.convert_to_functional(net, name, create_target_params=True)
        self.set_keys(**{f.name: (group, f.default) for f in fields(self._AcceptedKeys) if f.name != "terminated"})

    def network_keys(self) -> list:
        """The entries the networks read, from a transition's root and from its ``"next"``."""
        return list(dict.fromkeys(k for name in self.network_names for k in getattr(self, f"{name}_in_keys")))

    @property
    def in_keys(self) -> list:
        keys = self.tensor_keys
        net_keys = self.network_keys()
        return [*net_keys, keys.action, ("next", keys.reward), ("next", keys.terminated),
                *[("next", k) for k in net_keys]]

    def _run(self, name: str, params, tensordict: TensorDictBase, out_key: NestedKey) -> torch.Tensor:
        """Network ``name`` with ``params`` on the entries of ``tensordict`` it reads; its ``out_key``."""
        td = tensordict.select(*getattr(self, f"{name}_in_keys"), strict=False)
        with params.to_module(getattr(self, name)):
            getattr(self, name)(td)
        return td.get(out_key)
