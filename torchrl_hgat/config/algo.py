"""Algorithm component: HGAT-VB (value-based, paper Sec. 5.2)."""
from __future__ import annotations

from dataclasses import dataclass, field


def _f(default, help: str, **meta):
    return field(default=default, metadata={"help": help, **meta})


@dataclass
class HGATVBConfig:
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    name: str = _f("hgat_vb", "algorithm name (set with algo=NAME)")
    gamma: float = _f(0.95, "discount factor")
    double_dqn: bool = _f(False, "pick the next action with the online network")
    loss_function: str = _f("l2", "TD loss", choices=("l2", "l1", "smooth_l1"))
    target_update_interval: int = _f(5, "copy the online network to the target every this many updates")
    eps_init: float = _f(0.9, "exploration epsilon at the start (authors' code: 0.9)")
    eps_end: float = _f(0.3, "exploration epsilon after annealing (paper: 0.3)")
    eps_hold_frames: int = _f(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = _f(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


ALGOS = {"hgat_vb": HGATVBConfig}
