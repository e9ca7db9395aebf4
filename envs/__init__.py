"""The environments of torchrl_hgat: vectorised TorchRL ``EnvBase`` classes emitting the layout of docs/contract.md §2.

Also the rules both share that policies and benchmarks need: the action table and the distance helper.
"""
from ._common import ACTION_DIRECTIONS, N_ACTIONS, squared_distance
from .predator_prey import PredatorPreyEnv
from .uav_recon import UAVReconEnv

__all__ = ["UAVReconEnv", "PredatorPreyEnv", "ACTION_DIRECTIONS", "N_ACTIONS", "squared_distance"]
