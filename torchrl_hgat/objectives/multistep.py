"""n-step returns for multi-agent collector batches, written where the losses of this package read them."""
from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torch import nn


class AgentMultiStep(nn.Module):
    """Turns the one-step transitions of a collector batch ``[B, T]`` into n-step transitions, per agent.

    For the transition at t of world b, the window holds the ``m ≤ n_steps`` steps t … t+m−1: it stops after
    the first step whose ``("next", "done")`` is set and at the end of the batch. For each agent group g:

    - ``("next", g, "reward")`` becomes ``Σ_{k<m} gamma^k · r_{t+k}``, summed while the agent lives;
    - ``("next", g, "discount")`` ``[B, T, n_g, 1]`` is the factor on the bootstrapped value,
      ``gamma^m``, or 0 when the episode terminated or the agent died (``alive`` False) inside the window;
    - every other ``"next"`` entry (next states, masks, GRU state h') is the one of step t+m−1.

    The losses of this package use ``discount`` in place of ``gamma · (1 − terminated)`` where it is present.
    Meant as a collector ``postproc`` or applied to a batch before it enters the replay buffer.

    Args:
        n_steps: the window length n (1 gives the one-step transitions plus their ``discount``).
        gamma: the discount factor of the loss.
        groups: the agent groups whose rewards are summed.
    """

    def __init__(self, n_steps: int, gamma: float, groups) -> None:
        super().__init__()
        if int(n_steps) != n_steps or n_steps < 1:
            raise ValueError(f"n_steps must be an int >= 1, got {n_steps!r}")
        if not 0.0 <= gamma <= 1.0:
            raise ValueError(f"gamma must be in [0, 1], got {gamma!r}")
        self.n_steps, self.gamma, self.groups = int(n_steps), float(gamma), list(groups)

    def forward(self, data: TensorDictBase) -> TensorDictBase:
        if data.batch_dims != 2:
            raise ValueError(f"AgentMultiStep expects a batch [worlds, time], got batch_size {tuple(data.batch_size)}")
        B, T = data.batch_size
        next_td = data.get("next")
        done = next_td.get("done").squeeze(-1)  # [B, T]
        terminated = next_td.get("terminated").squeeze(-1)
        time = torch.arange(T, device=done.device)

        rewards, survives = {}, {}  # per group [B, T, n_g]: the reward of each step, and whether the agent goes on
        for g in self.groups:
            rewards[g] = next_td.get((g, "reward")).squeeze(-1)
            survives[g] = ~terminated.unsqueeze(-1).expand_as(rewards[g])
            alive = next_td.get((g, "alive"), None)
            if alive is not None:
                survives[g] = survives[g] & alive

        steps = torch.zeros(B, T, dtype=torch.long, device=done.device)
        ended = torch.zeros(B, T, dtype=torch.bool, device=done.device)  # the window closed before step k
        returns = {g: torch.zeros_like(r) for g, r in rewards.items()}
        live = {g: torch.ones_like(r, dtype=torch.bool) for g, r in rewards.items()}
        for k in range(self.n_steps):  # a loop over the window, not over worlds or agents
            index = (time + k).clamp(max=T - 1)
            in_window = (time + k < T) & ~ended  # [B, T]
            for g in self.groups:
                step_in = in_window.unsqueeze(-1) & live[g]
                returns[g] = torch.where(step_in, returns[g] + self.gamma ** k * rewards[g][:, index], returns[g])
                live[g] = torch.where(step_in, live[g] & survives[g][:, index], live[g])
            steps += in_window.long()
            ended |= ~in_window | done[:, index]

        last = time + steps - 1  # [B, T]: the step whose "next" the window bootstraps from
        out = data.clone(False)
        out.set("next", next_td[torch.arange(B, device=done.device).unsqueeze(-1), last])
        discount = self.gamma ** steps.to(torch.get_default_dtype())
        for g in self.groups:
            out.set(("next", g, "reward"), returns[g].unsqueeze(-1))
            out.set(("next", g, "discount"), (discount.unsqueeze(-1) * live[g]).unsqueeze(-1))
        return out
