"""Algorithm component: HGAT-VB (value-based, paper Sec. 5.2) or HGAT-AC (actor–critic, Sec. 5.3)."""
from __future__ import annotations

from dataclasses import dataclass

from ._field import option


@dataclass
class HGATVBConfig:
    """HGAT-VB: recurrent DQN per agent group (eq. 12–13), epsilon-greedy exploration (eq. 11)."""

    name: str = option("hgat_vb", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    double_dqn: bool = option(False, "pick the next action with the online network")
    loss_function: str = option("l2", "TD loss", choices=("l2", "l1", "smooth_l1"))
    target_update_interval: int = option(5, "copy the online network to the target every this many updates")
    eps_init: float = option(0.9, "exploration epsilon at the start (authors' code: 0.9)")
    eps_end: float = option(0.3, "exploration epsilon after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


@dataclass
class HGATACConfig:
    """HGAT-AC: actor and critic per agent group (eq. 14–17), soft target updates, epsilon-categorical."""

    name: str = option("hgat_ac", "algorithm name (set with algo=NAME)")
    gamma: float = option(0.95, "discount factor")
    n_steps: int = option(1, "n-step returns: rewards summed over this many steps before bootstrapping (paper: 1)")
    loss_function: str = option("l2", "critic TD loss", choices=("l2", "l1", "smooth_l1"))
    tau: float = option(0.01, "soft target update rate of the target actor and critic (paper: 0.01)")
    eps_init: float = option(0.9, "probability of a uniform action instead of a sample of pi at the start")
    eps_end: float = option(0.3, "that probability after annealing (paper: 0.3)")
    eps_hold_frames: int = option(0, "frames at eps_init before annealing starts")
    eps_decay_frames: int = option(100_000, "frames over which epsilon goes linearly from eps_init to eps_end")


ALGOS = {"hgat_vb": HGATVBConfig, "hgat_ac": HGATACConfig}
