"""TorchRL ``LossModule``s of HGAT-VB and HGAT-AC."""
from .actor_critic import HGATActorCriticLoss
from .dqn import RecurrentDQNLoss

__all__ = ["HGATActorCriticLoss", "RecurrentDQNLoss"]
