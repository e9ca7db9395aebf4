"""Pieces both environments share: the action set, kinematics, masks, specs and argument checks."""
from __future__ import annotations

import numbers

import torch
from torchrl.data import Binary, Categorical, Composite, Unbounded

#: The 5 discrete actions as unit accelerations: +x, -x, +y, -y, none (docs/contract.md §5); the project's only table.
ACTION_DIRECTIONS = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.0, 0.0))
N_ACTIONS = len(ACTION_DIRECTIONS)
#: Length of a timeslot.
DT = 1.0


def check_int(name: str, value, minimum: int) -> int:
    """Return ``value`` as an int, or raise ``ValueError`` naming ``name`` unless it is an int >= minimum."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def check_positive(name: str, value) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` naming ``name`` unless it is a number > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value > 0:
        raise ValueError(f"{name} must be a number > 0, got {value!r}")
    return float(value)


def check_non_negative(name: str, value) -> float:
    """Return ``value`` as a float, or raise ``ValueError`` naming ``name`` unless it is a number >= 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not value >= 0:
        raise ValueError(f"{name} must be a number >= 0, got {value!r}")
    return float(value)


def check_device(device) -> torch.device | None:
    """Return ``device`` as a ``torch.device`` (None stays None), or raise ``ValueError`` unless this machine has it."""
    if device is None:
        return None
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as error:
        raise ValueError(f"device must be a device this machine has, such as 'cpu', got {device!r} ({error})") from None
    backend = getattr(torch, dev.type, None)
    if dev.type == "cpu" or not hasattr(backend, "is_available"):  # e.g. "meta": nothing to check
        return dev
    if not backend.is_available():
        raise ValueError(f"device {str(dev)!r} is not available on this machine "
                         f"(torch.{dev.type}.is_available() is False); use device='cpu'")
    count = backend.device_count() if hasattr(backend, "device_count") else None
    if dev.index is not None and count is not None and dev.index >= count:
        raise ValueError(f"device {str(dev)!r} is not available on this machine "
                         f"(torch.{dev.type}.device_count() is {count}); use an index below {count} or device='cpu'")
    return dev


def check_actions(key, action: torch.Tensor) -> torch.Tensor:
    """Raise ``ValueError`` naming ``key`` if an action lies outside 0..4; return it as int64."""
    if action.is_floating_point() or action.is_complex():
        raise ValueError(f"action {key} must hold integers in 0..{N_ACTIONS - 1}, got dtype {action.dtype}")
    if action.numel() and bool(((action < 0) | (action >= N_ACTIONS)).any()):
        bad = action[(action < 0) | (action >= N_ACTIONS)].unique().tolist()
        raise ValueError(f"action {key} must be in 0..{N_ACTIONS - 1}, got {bad}")
    return action.long()


def make_generator(device: torch.device, seed: int | None) -> torch.Generator:
    """A generator on ``device``; unseeded ones draw their seed from torch's global RNG."""
    if seed is None:
        seed = int(torch.randint(0, 2**62, (1,)).item())
    return torch.Generator(device=device).manual_seed(int(seed))


def move(state: torch.Tensor, action: torch.Tensor, acc: float, max_speed: float, area_size: float,
         directions: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """One timeslot of kinematics.

    ``v <- v + a·dt`` scaled back to ``|v| <= max_speed``, ``P <- P + v·dt``; a position that leaves
    ``[0, area_size]²`` is clamped to it and the velocity component across that wall set to 0.

    Args: state ``[B, k, 4]`` (x, y, vx, vy); action int64 ``[B, k]``; directions ``[5, 2]``.
    Returns: the new state ``[B, k, 4]`` and ``hit_wall`` bool ``[B, k]``.
    """
    pos, vel = state[..., :2], state[..., 2:]
    vel = vel + directions[action] * (acc * DT)
    speed = vel.norm(dim=-1, keepdim=True)
    vel = torch.where(speed > max_speed, vel * (max_speed / speed.clamp_min(1e-12)), vel)
    pos = pos + vel * DT
    outside = (pos < 0) | (pos > area_size)
    pos = pos.clamp(0.0, area_size)
    vel = vel.masked_fill(outside, 0.0)
    return torch.cat([pos, vel], dim=-1), outside.any(dim=-1)


def within(a: torch.Tensor, b: torch.Tensor, radius: float) -> torch.Tensor:
    """``[B, n, m]`` bool: True where ``|a_i - b_j| < radius`` (strict), for positions a ``[B, n, 2]``, b ``[B, m, 2]``."""
    return squared_distance(a, b) < radius * radius


def squared_distance(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``[..., n, m]`` squared Euclidean distances between positions a ``[..., n, 2]`` and b ``[..., m, 2]``.

    The one distance rule of the project: the envs' masks and coverage, the heuristics and the benchmarks use it.
    """
    dx = a[..., 0].unsqueeze(-1) - b[..., 0].unsqueeze(-2)  # per coordinate: no [B, n, m, 2] temporary
    dy = a[..., 1].unsqueeze(-1) - b[..., 1].unsqueeze(-2)
    return dx * dx + dy * dy


def reset_mask(tensordict, batch_size: torch.Size, device: torch.device) -> torch.Tensor:
    """``[B]`` bool: the worlds to reset (all when ``tensordict`` has no ``"_reset"`` entry)."""
    if tensordict is not None and "_reset" in tensordict.keys():
        return tensordict.get("_reset").reshape(batch_size[0], -1).any(-1)
    return torch.ones(batch_size, dtype=torch.bool, device=device)


def given_state(tensordict, key, shape: tuple[int, ...], area_size: float) -> torch.Tensor | None:
    """The entity states ``tensordict[key]`` a user passed to ``reset``, checked; None when absent."""
    if tensordict is None or key not in tensordict.keys(True, True):
        return None
    value = tensordict.get(key)
    if tuple(value.shape) != tuple(shape):
        raise ValueError(f"reset state {key} must have shape {tuple(shape)}, got {tuple(value.shape)}")
    pos = value[..., :2]
    if bool(((pos < 0) | (pos > area_size)).any()):
        raise ValueError(f"reset state {key}: positions must lie in [0, {area_size}]")
    return value


def group_spec(batch: int, n: int, device, **entries) -> Composite:
    """A Composite of shape ``[B, n]`` holding ``entries``."""
    return Composite(entries, shape=(batch, n), device=device)


def state_spec(batch: int, n: int, dim: int, device) -> Unbounded:
    return Unbounded(shape=(batch, n, dim), dtype=torch.float32, device=device)


def mask_spec(batch: int, n: int, m: int, device) -> Binary:
    return Binary(shape=(batch, n, m), dtype=torch.bool, device=device)


def action_spec(batch: int, n: int, device) -> Categorical:
    return Categorical(N_ACTIONS, shape=(batch, n), dtype=torch.int64, device=device)


def reward_spec(batch: int, n: int, device) -> Unbounded:
    return Unbounded(shape=(batch, n, 1), dtype=torch.float32, device=device)


def done_spec(batch: int, device) -> Composite:
    flag = Categorical(2, shape=(batch, 1), dtype=torch.bool, device=device)
    return Composite(done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=(batch,), device=device)


def metrics_spec(batch: int, names, device) -> Composite:
    return Composite({name: Unbounded(shape=(batch, 1), device=device) for name in names},
                     shape=(batch,), device=device)
