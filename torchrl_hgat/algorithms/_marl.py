"""What the TorchRL multi-agent baselines (``mappo``, ``ippo``, ``iql``, ``qmix``) share: the flat per-agent
observation they read, their parameter-shared ``MultiAgentMLP`` and per-agent done flags.

The flat observation of group ``a`` is ``(a, "observation")`` ``[*, n_a, D]`` where the env has one (VMAS
tasks), else the padded vector ``(a, "padded_obs")`` of :class:`~torchrl_hgat.transforms.PaddedObservation`
(UAV recon, predator–prey). The networks are built for the env's N and ``D``: the padded vector grows with
the numbers of agents and entities, and so do a centralised critic's and QMIX's mixer's inputs, so such a
checkpoint runs only at the sizes it was trained at (``load_networks`` refuses another N with that reason); a
decentralised network (``ippo``, ``iql``) on a VMAS observation of fixed size runs at any N.
"""
from __future__ import annotations

from tensordict import TensorDictBase
from torch import nn
from torchrl.modules import MultiAgentMLP

from ..transforms import PaddedObservation, padded_size


def flat_obs(env, group: str) -> tuple[str, int]:
    """``(key, D)``: the flat observation entry of ``group`` (``"observation"`` where the env has
    ``(group, "observation")``, else ``"padded_obs"``) and its length."""
    spec = env.full_observation_spec
    if (group, "observation") in spec.keys(True):
        return "observation", spec[(group, "observation")].shape[-1]
    return "padded_obs", padded_size(env, group)


def group_sizes(env, group: str) -> tuple[int, int]:
    """``(n_agents, n_actions)`` of ``group``, from its categorical action spec ``[*, n_a]``."""
    spec = env.full_action_spec[(group, "action")]
    return spec.shape[-1], spec.space.n


def flat_obs_transforms(env, groups, normalize_states: bool) -> list:
    """:class:`PaddedObservation` for the groups of ``groups`` that have no observation of their own."""
    padded = [g for g in groups if flat_obs(env, g)[0] == "padded_obs"]
    return [PaddedObservation.from_env(env, padded, normalize_states)] if padded else []


#: the hidden-layer activations of the MLP baselines (``algo.activation``)
ACTIVATIONS = {"tanh": nn.Tanh, "relu": nn.ReLU}


def agent_mlp(n_inputs: int, n_outputs: int, n_agents: int, centralized: bool, hidden: int,
              depth: int, activation: str = "tanh") -> MultiAgentMLP:
    """``[*, n_agents, n_inputs] -> [*, n_agents, n_outputs]``: TorchRL's ``MultiAgentMLP`` with shared parameters,
    ``depth`` hidden layers of ``hidden`` units of ``activation`` (one of :data:`ACTIVATIONS`; TorchRL's sota
    multiagent recipes use ``tanh``); ``centralized`` reads every agent's input."""
    return MultiAgentMLP(n_agent_inputs=n_inputs, n_agent_outputs=n_outputs, n_agents=n_agents, centralized=centralized,
                         share_params=True, depth=depth, num_cells=hidden, activation_class=ACTIVATIONS[activation])


def agent_done(batch: TensorDictBase, groups) -> TensorDictBase:
    """Writes ``("next", a, "done")`` and ``("next", a, "terminated")`` bool ``[*, n_a, 1]`` for each group ``a``:
    the root flags expanded to the agents (what TorchRL's multi-agent losses read, as the sota scripts'
    ``DoneTransform``), and True for an agent not alive after the step (``("next", a, "alive")`` False, prey):
    its return ends where it dies. Returns ``batch``."""
    nxt = batch.get("next")
    for a in groups:
        shape = nxt.get((a, "reward")).shape
        dead = nxt.get((a, "alive"), None)
        for key in ("done", "terminated"):
            flag = nxt.get(key).unsqueeze(-2).expand(shape)
            nxt.set((a, key), flag if dead is None else flag | ~dead.unsqueeze(-1))
    return batch
