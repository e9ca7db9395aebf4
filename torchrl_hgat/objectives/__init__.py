"""TorchRL ``LossModule``s of HGAT-VB and HGAT-AC."""
from .actor_critic import HGATActorCriticLoss
from .dqn import RecurrentDQNLoss
from .multistep import AgentMultiStep

__all__ = ["AgentMultiStep", "HGATActorCriticLoss", "RecurrentDQNLoss"]
