"""Exploration policies: epsilon-greedy over Q-values (eq. 11) and epsilon-categorical over an actor.

Both act only under ``ExplorationType.RANDOM`` (TorchRL's default while collecting); under
``set_exploration_type(DETERMINISTIC)`` they are greedy. Both keep ``eps`` as a buffer with TorchRL's
linear annealing ``step(frames)`` from ``eps_init`` to ``eps_end`` over ``annealing_num_steps`` frames.
Decisions are drawn independently per agent: actions are ``(a, "action")`` int64 ``[*, n_a]``.
"""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase, TensorDictSequential
from torchrl.data import Categorical
from torchrl.envs.utils import ExplorationType, exploration_type
from torchrl.modules import EGreedyModule, QValueModule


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


class EpsilonCategorical(TensorDictModuleBase):
    """The paper's epsilon-categorical policy (Sec. 5.3): ``a ~ pi`` with probability 1 - eps, else uniform.

    Reads ``(group, logits_key)`` ``[*, n_a, n_actions]``, writes ``(group, "action")`` int64 ``[*, n_a]``;
    argmax of the logits outside ``ExplorationType.RANDOM``.
    """

    def __init__(
        self,
        group: str,
        eps_init: float = 0.3,
        eps_end: float | None = None,
        annealing_num_steps: int = 1,
        logits_key: str = "logits",
    ) -> None:
        eps_end = eps_init if eps_end is None else eps_end
        if not 0.0 <= eps_end <= eps_init <= 1.0:
            raise ValueError(f"need 0 <= eps_end <= eps_init <= 1, got {eps_init=} {eps_end=}")
        super().__init__()
        self.in_keys = [(group, logits_key)]
        self.out_keys = [(group, "action")]
        self.register_buffer("eps_init", torch.tensor(float(eps_init)))
        self.register_buffer("eps_end", torch.tensor(float(eps_end)))
        self.register_buffer("eps", torch.tensor(float(eps_init)))
        self.annealing_num_steps = annealing_num_steps

    def step(self, frames: int = 1) -> None:
        """Anneal eps linearly by ``frames`` frames towards ``eps_end``."""
        delta = (self.eps_init - self.eps_end) * frames / self.annealing_num_steps
        self.eps.copy_(torch.maximum(self.eps_end, self.eps - delta))

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        logits = tensordict.get(self.in_keys[0])
        if exploration_type() in (ExplorationType.RANDOM, None):
            probs = torch.softmax(logits.float(), dim=-1)
            sampled = torch.multinomial(probs.reshape(-1, probs.shape[-1]), 1).reshape(probs.shape[:-1])
            uniform = torch.randint_like(sampled, probs.shape[-1])
            explore = torch.rand(sampled.shape, device=logits.device) < self.eps
            action = torch.where(explore, uniform, sampled)
        else:
            action = logits.argmax(dim=-1)
        tensordict.set(self.out_keys[0], action)
        return tensordict


def eps_categorical_policy(
    actor, eps_init: float = 0.3, eps_end: float | None = None, annealing_num_steps: int = 1
) -> TensorDictSequential:
    """``actor -> EpsilonCategorical`` for agent group ``actor.group``; ``policy[-1]`` holds ``eps``."""
    explore = EpsilonCategorical(actor.group, eps_init, eps_end, annealing_num_steps, logits_key=actor.out_name)
    return TensorDictSequential(actor, explore)
