"""Exploration policies: epsilon-greedy over Q-values (eq. 11) and epsilon-categorical over an actor.

Both are TorchRL modules ending in the same ``EGreedyModule`` (:func:`random_actions`): they explore only
under ``ExplorationType.RANDOM`` (TorchRL's default while collecting); under
``set_exploration_type(DETERMINISTIC)`` they are greedy. Both keep ``eps`` as a buffer with TorchRL's
linear annealing ``step(frames)`` from ``eps_init`` to ``eps_end`` over ``annealing_num_steps`` frames.
Decisions are drawn independently per agent: actions are ``(a, "action")`` int64 ``[*, n_a]``.
"""
from __future__ import annotations

import torch
from tensordict.nn import InteractionType, TensorDictModuleBase, TensorDictSequential
from torchrl.data import Categorical
from torchrl.modules import EGreedyModule, ProbabilisticActor, QValueModule


def random_actions(group: str, n_actions: int, eps_init: float = 0.3, eps_end: float | None = None,
                   annealing_num_steps: int = 1) -> EGreedyModule:
    """An ``EGreedyModule`` that replaces each agent's ``(group, "action")`` ``[*, n_a]`` by a uniform one with
    probability ``eps``; placed after any policy (a Q-value head, a heuristic) that writes that action."""
    return EGreedyModule(
        Categorical(n_actions),
        eps_init=float(eps_init),
        eps_end=float(eps_init if eps_end is None else eps_end),
        annealing_num_steps=annealing_num_steps,
        action_key=(group, "action"),
    )


def egreedy_policy(
    qnet, eps_init: float = 0.3, eps_end: float | None = None, annealing_num_steps: int = 1
) -> TensorDictSequential:
    """``qnet -> QValueModule -> EGreedyModule`` for agent group ``qnet.group``.

    Writes ``(a, "action")`` ``[*, n_a]``, ``(a, "chosen_action_value")`` ``[*, n_a, 1]`` beside
    ``(a, "action_value")``. The random actions come from a scalar ``Categorical(n_actions)`` spec, so the
    policy runs at any number of agents. ``policy[-1]`` is the ``EGreedyModule`` (``eps``, ``step``).
    """
    a = qnet.group
    qvalue = QValueModule(
        action_space="categorical",
        action_value_key=(a, "action_value"),
        out_keys=[(a, "action"), (a, "action_value"), (a, "chosen_action_value")],
    )
    return TensorDictSequential(qnet, qvalue, random_actions(a, qnet.n_actions, eps_init, eps_end, annealing_num_steps))


def eps_categorical_policy(
    actor, eps_init: float = 0.3, eps_end: float | None = None, annealing_num_steps: int = 1
) -> TensorDictSequential:
    """The paper's epsilon-categorical policy (Sec. 5.3) for agent group ``actor.group``: ``a ~ pi`` with
    probability 1 - eps, else uniform, drawn independently per agent.

    ``ProbabilisticActor(actor, Categorical(logits))`` samples ``(a, "action")`` int64 ``[*, n_a]`` from the
    actor's ``(a, actor.out_name)`` logits ``[*, n_a, n_actions]``, then :func:`random_actions` replaces each
    agent's action by a uniform one with probability ``eps`` (the same mixture). Outside
    ``ExplorationType.RANDOM`` it takes the argmax of the logits. ``policy[-1]`` holds ``eps`` (``step``).
    """
    a = actor.group
    sampler = ProbabilisticActor(actor, in_keys={"logits": (a, actor.out_name)}, out_keys=[(a, "action")],
                                 distribution_class=torch.distributions.Categorical,
                                 default_interaction_type=InteractionType.RANDOM)
    return TensorDictSequential(sampler, random_actions(a, actor.n_actions, eps_init, eps_end, annealing_num_steps))


def set_epsilon(policy: TensorDictModuleBase, eps: float) -> None:
    """Set the exploration epsilon of every epsilon module (``EGreedyModule``) inside ``policy``."""
    for module in policy.modules():
        if isinstance(module, EGreedyModule):
            module.eps.fill_(eps)
