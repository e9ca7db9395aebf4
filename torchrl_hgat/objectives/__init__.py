"""TorchRL ``LossModule``s: HGAT-VB and DQN/DGN (:class:`RecurrentDQNLoss`), HGAT-AC
(:class:`HGATActorCriticLoss`), MADDPG and HAMA (:class:`MADDPGLoss`); per-agent n-step returns."""
from .actor_critic import HGATActorCriticLoss
from .dqn import RecurrentDQNLoss
from .maddpg import MADDPGLoss
from .multistep import AgentMultiStep

__all__ = ["AgentMultiStep", "HGATActorCriticLoss", "MADDPGLoss", "RecurrentDQNLoss"]
