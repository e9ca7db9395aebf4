"""Checkpoints: written atomically, loaded whole (to resume) or one agent group at a time (to act)."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch

from .config import Config, from_dict

FORMAT_VERSION = 1


def save_checkpoint(path: str | os.PathLike, state: dict) -> Path:
    """Write ``state`` to ``path`` through a temporary file and a rename, so a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name + ".", suffix=".tmp")
    os.close(fd)
    try:
        torch.save({"format_version": FORMAT_VERSION, **state}, tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file private; give it the usual permissions
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def load_checkpoint(path: str | os.PathLike) -> dict:
    """The dict a checkpoint holds; ``ValueError`` if ``path`` is no torchrl_hgat checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"checkpoint {str(path)!r} does not exist")
    state = torch.load(path, map_location="cpu", weights_only=False)
    if not isinstance(state, dict) or "format_version" not in state or "config" not in state:
        raise ValueError(f"{str(path)!r} is not a torchrl_hgat checkpoint")
    return state


def checkpoint_config(state: dict) -> Config:
    """The :class:`Config` a checkpoint was trained with."""
    return from_dict(state["config"])


def load_networks(state: dict, env, groups=None) -> dict:
    """The trained networks of ``groups`` (all trained groups when None), built for ``env`` and loaded.

    A network depends on the state sizes of the entity groups only, so ``env`` may have other numbers of
    agents and entities than the env it was trained on.
    """
    from .train import build_networks

    cfg = checkpoint_config(state)
    trained = list(state["networks"])
    groups = trained if groups is None else list(groups)
    missing = [g for g in groups if g not in trained]
    if missing:
        raise ValueError(f"checkpoint holds no network for group(s) {missing}; it has {trained}")
    nets = build_networks(cfg, env, groups)
    for g, net in nets.items():
        net.load_state_dict(state["networks"][g])
    return nets
