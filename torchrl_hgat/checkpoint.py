"""Checkpoints: written atomically, loaded whole (to resume) or one agent group at a time (to act); a policy
exported alone (:func:`export_policy`) loads the same way for acting."""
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
    try:
        state = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as err:  # truncated, empty or foreign files fail in many ways (EOFError, UnpicklingError, ...)
        reason = str(err).strip().splitlines()[0] if str(err).strip() else type(err).__name__
        raise ValueError(f"{str(path)!r} is not a readable torchrl_hgat checkpoint ({reason})") from None
    if not isinstance(state, dict) or "format_version" not in state or "config" not in state:
        raise ValueError(f"{str(path)!r} is not a torchrl_hgat checkpoint")
    return state


#: the suffix of benchmarks/vmas_baselines.py's former ``algo=NAME_vs_flee`` (``algo=NAME`` with the good agents
#: fleeing, now ``training.fixed_groups=agent=flee_nearest_adversary``)
VS_FLEE = "_vs_flee"


def checkpoint_config(state: dict) -> Config:
    """The :class:`Config` a checkpoint was trained with; one stored before ``model.frame`` existed is absolute,
    one before ``training.fixed_groups`` existed has every group learn, and one of ``algo=NAME_vs_flee`` reads as
    ``algo=NAME training.fixed_groups=agent=flee_nearest_adversary``."""
    data = state["config"]
    if "frame" not in data["model"]:
        data = {**data, "model": {**data["model"], "frame": "absolute"}}
    name = data["algo"]["name"]
    if name.endswith(VS_FLEE):
        data = {**data, "algo": {**data["algo"], "name": name[:-len(VS_FLEE)]},
                "training": {**data["training"], "fixed_groups": "agent=flee_nearest_adversary"}}
    return from_dict(data)


def load_networks(state: dict, env, groups=None, env_cfg=None) -> dict:
    """The trained networks of ``groups`` (all trained groups when None), built for ``env`` and loaded.

    A network depends on the state sizes of the entity groups only, so ``env`` may have other numbers of
    agents and entities than the env it was trained on; one whose input grows with them (DQN's padded vector)
    does not, and raises one ``ValueError`` line naming the sizes (``env_cfg``: ``env``'s config, to name them).
    """
    from .algorithms import get_algorithm

    cfg = checkpoint_config(state)
    trained = list(state["networks"])
    groups = trained if groups is None else list(groups)
    missing = [g for g in groups if g not in trained]
    if missing:
        raise ValueError(f"checkpoint holds no network for group(s) {missing}; it has {trained}")
    nets = get_algorithm(cfg).build_networks(env, groups)
    for g, net in nets.items():
        try:
            net.load_state_dict(state["networks"][g])
        except (RuntimeError, ValueError):
            sizes = {k: v for k, v in vars(cfg.env).items() if k.startswith("n_")}
            wanted = {k: v for k, v in vars(env_cfg).items() if k.startswith("n_")} if env_cfg is not None else {}
            changed = [k for k in sizes if k in wanted and wanted[k] != sizes[k]]
            here = ", ".join(f"{k}={wanted[k]}" for k in changed) or "this env's sizes"
            raise ValueError(f"{cfg.algo.name}'s {g!r} network has a fixed input size: it runs only at the sizes it "
                             f"was trained at ({', '.join(f'{k}={v}' for k, v in sizes.items())}) and cannot run at "
                             f"{here}; evaluate it at those, or train an HGAT network, which takes any number of "
                             f"agents (docs/team_size.md)") from None
    return nets


def relative_path(path: str) -> str:
    """``path`` relative to the working directory where it lies below it, else its last part if absolute (what an
    exported policy records of the folders it was trained in, without the machine's absolute paths)."""
    p = Path(path)
    if not p.is_absolute():
        return path
    try:
        return p.relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return p.name


def export_policy(checkpoint, out) -> Path:
    """Write the policy of ``checkpoint`` alone to ``out``: config, networks, counters and versions, without the
    losses' target copies, the optimisers, the RNG and logger state; the config's folders relative
    (:func:`relative_path`). ``evaluate``, ``tournament`` and :func:`load_networks` read it as they read a
    checkpoint; it cannot resume training."""
    state = load_checkpoint(checkpoint)
    keep = {k: state[k] for k in ("config", "networks", "counters", "epsilon", "versions") if k in state}
    if "config" in keep:
        training = {**keep["config"]["training"]}
        training.update({k: relative_path(training[k]) for k in ("out_dir", "resume") if training.get(k)})
        keep["config"] = {**keep["config"], "training": training}
    return save_checkpoint(out, {**keep, "exported_from": relative_path(str(checkpoint))})
