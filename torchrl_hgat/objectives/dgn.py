"""DGN's loss: DQN (eq. 12–13) plus the temporal relation regulariser of Jiang et al. (ICLR 2020, Sec. 3.3)."""
from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModuleBase

from .dqn import RecurrentDQNLoss


class DGNLoss(RecurrentDQNLoss):
    """:class:`RecurrentDQNLoss` plus ``loss_relation = relation_coef · mean_i KL(G(O_i; θ) || G(O'_i; θ'))``.

    ``G`` is the attention of the value network's last relation layer (``value_network.relation(td)``,
    ``[B, heads, n_a, n_a]``): the online network on the transition's observations against the target
    network on the next ones (held constant), averaged over heads and agents; probabilities are clamped at
    1e-8 inside the logarithms, so a neighbour that left the range costs a large but finite penalty. With
    ``relation_coef = 0`` (default) ``loss_relation`` is 0 and the loss is DQN's.
    """

    out_keys = [*RecurrentDQNLoss.out_keys, "loss_relation"]

    def __init__(self, value_network: TensorDictModuleBase, group: str | None = None, *, relation_coef: float = 0.0,
                 **kwargs) -> None:
        if not relation_coef >= 0:
            raise ValueError(f"relation_coef must be >= 0, got {relation_coef!r}")
        super().__init__(value_network, group, **kwargs)
        self.relation_coef = float(relation_coef)

    def _relation(self, params, tensordict: TensorDictBase) -> torch.Tensor:
        td = tensordict.select(*self.value_network_in_keys, strict=False)
        with params.to_module(self.value_network):
            return self.value_network.relation(td)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        if not self.relation_coef:
            out.set("loss_relation", torch.zeros((), device=out.device))
            return out
        p = self._relation(self.value_network_params, tensordict)
        with torch.no_grad():
            q = self._relation(self.target_value_network_params, tensordict.get("next"))
        kl = (p * (p.clamp_min(1e-8).log() - q.clamp_min(1e-8).log())).sum(-1)  # [B, heads, n_a]
        out.set("loss_relation", self.relation_coef * kl.mean())
        return out
