"""The env a policy runs in: the configured scenario, episode returns, and the networks' recurrent state."""
from __future__ import annotations

from torchrl.envs import Compose, RewardSum, TransformedEnv

from .modules import make_recurrent_transform


def make_env(env_cfg, modules=(), num_envs: int | None = None, seed: int | None = None, device="cpu",
             extra_transforms=()):
    """``TransformedEnv(env_cfg.make(...), RewardSum [+ InitTracker + hidden-state primer] [+ extra])``.

    ``RewardSum`` writes each agent group's ``(group, "episode_reward")``; the recurrent transform
    (:func:`~torchrl_hgat.modules.make_recurrent_transform`) is added for the recurrent modules among
    ``modules`` (TensorDict modules with ``group``, ``hidden_key``, ``hidden`` and ``gru``);
    ``extra_transforms`` are functions ``base env -> [Transform]`` (e.g. an algorithm's ``env_transforms``).
    """
    base = env_cfg.make(num_envs=num_envs, seed=seed, device=device)
    groups = list(base.group_map)
    transforms = [RewardSum(in_keys=[(g, "reward") for g in groups], out_keys=[(g, "episode_reward") for g in groups])]
    recurrent = [m for m in modules if getattr(m, "gru", False)]
    if recurrent:
        transforms.append(make_recurrent_transform(base, *recurrent))
    transforms += [t for make in extra_transforms for t in make(base)]
    return TransformedEnv(base, Compose(*transforms))
