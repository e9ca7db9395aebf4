"""TorchRL ``LossModule``s of HGAT-VB and HGAT-AC."""
from .dqn import RecurrentDQNLoss

__all__ = ["RecurrentDQNLoss"]
