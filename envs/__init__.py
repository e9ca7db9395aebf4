"""The environments of torchrl_hgat: vectorised TorchRL ``EnvBase`` classes emitting the layout of DESIGN.md §2."""
from .predator_prey import PredatorPreyEnv
from .uav_recon import UAVReconEnv

__all__ = ["UAVReconEnv", "PredatorPreyEnv"]
