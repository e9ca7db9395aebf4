"""TorchRL ``LossModule`` classes: HGAT-VB and DQN (:class:`RecurrentDQNLoss`), DGN (:class:`DGNLoss`), HGAT-AC
(:class:`HGATActorCriticLoss`), MADDPG and HAMA (:class:`MADDPGLoss`); per-agent n-step returns."""
from .actor_critic import HGATActorCriticLoss
from .dgn import DGNLoss
from .dqn import RecurrentDQNLoss
from .maddpg import MADDPGLoss
from .multistep import AgentMultiStep

__all__ = ["AgentMultiStep", "DGNLoss", "HGATActorCriticLoss", "MADDPGLoss", "RecurrentDQNLoss"]
