"""The environments of torchrl_hgat: vectorised TorchRL ``EnvBase`` classes emitting the layout of docs/contract.md §2.

Also the rules both share that policies and benchmarks need: the action table and the distance helper.
The interop envs (VMAS scenarios, PettingZoo ``ParallelEnv`` classes) import their optional package on first use.
"""
from importlib import import_module

from ._common import ACTION_DIRECTIONS, N_ACTIONS, squared_distance
from .predator_prey import PredatorPreyEnv
from .uav_recon import UAVReconEnv

_OPTIONAL = {  # name -> module (needs the extra named in pyproject: vmas, pettingzoo)
    "VmasEntityEnv": ".vmas",
    "UAVReconParallelEnv": ".pettingzoo_envs",
    "PredatorPreyParallelEnv": ".pettingzoo_envs",
}

__all__ = ["UAVReconEnv", "PredatorPreyEnv", "ACTION_DIRECTIONS", "N_ACTIONS", "squared_distance", *_OPTIONAL]


def __getattr__(name):
    if name in _OPTIONAL:
        return getattr(import_module(_OPTIONAL[name], __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
