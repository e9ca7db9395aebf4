"""Evaluation: run whole episodes of a policy in parallel worlds and report the episode metrics.

All worlds start together and are read at their first end (T timeslots for UAV recon; the last prey's
fall or T for predator–prey), so ``episodes`` worlds give ``episodes`` independent episodes.
"""
from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torchrl.envs import EnvBase
from torchrl.envs.utils import ExplorationType, set_exploration_type, step_mdp


@torch.no_grad()
def run_episodes(env: EnvBase, policy: TensorDictModuleBase, max_steps: int | None = None) -> TensorDictBase:
    """Final ``("next","metrics")`` of one episode per world: a TensorDict ``[B]`` of ``[B, 1]`` entries.

    ``env`` must hold everything the policy reads (e.g. the recurrent transform); the policy runs under
    ``ExplorationType.RANDOM`` so that epsilon policies explore at their own ``eps`` (set it to 0 for greedy).
    """
    steps = max_steps or getattr(env, "base_env", env).episode_length
    td = env.reset()
    final = None
    finished = torch.zeros(env.batch_size, dtype=torch.bool, device=env.device)
    with set_exploration_type(ExplorationType.RANDOM):
        for _ in range(steps):
            td = env.step(policy(td))
            metrics = td.get(("next", "metrics"))
            done = td.get(("next", "done")).reshape(finished.shape)
            final = metrics.clone() if final is None else final
            newly = done & ~finished
            final[newly] = metrics[newly]
            finished |= done
            if bool(finished.all()):
                break
            td = step_mdp(td)
    return final


def summarize(metrics: TensorDictBase) -> dict:
    """``{name: {"mean", "std", "n"}}`` over worlds of each ``[B, 1]`` metric."""
    out = {}
    for name, value in metrics.items():
        v = value.float().reshape(-1)
        out[name] = {"mean": v.mean().item(), "std": v.std(unbiased=False).item() if v.numel() > 1 else 0.0,
                     "n": v.numel()}
    return out


def evaluate(make_env, make_policy, episodes: int, chunk: int = 64) -> dict:
    """Summary of ``episodes`` episodes, run ``chunk`` worlds at a time.

    ``make_env(num_envs, seed)`` returns an env ready for the policy; ``make_policy(env)`` its policy.
    Chunk c uses seed ``c`` so that results are reproducible and chunks differ.
    """
    results = []
    for c in range(math.ceil(episodes / chunk)):
        n = min(chunk, episodes - c * chunk)
        env = make_env(n, c)
        results.append(run_episodes(env, make_policy(env)))
    return summarize(torch.cat(results, 0))
