"""Recurrent state of the HGAT networks inside TorchRL envs and collectors.

``make_recurrent_transform(env, *nets)`` gives ``Compose(InitTracker(), TensorDictPrimer(...))``:

- the primer declares ``(a, hidden_key)`` float ``[B, n_a, H]`` in the observation spec, so that the env
  carries ``("next", a, hidden_key)`` written by a network to ``(a, hidden_key)`` of the next step, and
  writes zeros there at reset;
- ``InitTracker`` writes ``"is_init"`` ``[B, 1]`` (True at the first step of an episode, also in worlds
  reset inside a rollout); the networks zero the state of those worlds before using it.
"""
from __future__ import annotations

import torch
from torchrl.data import Composite, Unbounded
from torchrl.envs import Compose, InitTracker, TensorDictPrimer


def hidden_primer(env, *nets) -> TensorDictPrimer:
    """A zero-valued primer for the hidden state of every recurrent network in ``nets``.

    Each net needs ``group``, ``hidden_key``, ``hidden`` and ``gru`` (HGATQNet/HGATActor/HGATCritic);
    the shape ``[B, n_a, H]`` is read from ``env.full_observation_spec[(a, "state")]``.
    """
    obs_spec = env.full_observation_spec
    groups: dict[str, dict[str, Unbounded]] = {}
    for net in nets:
        if not net.gru:
            continue
        shape = obs_spec[(net.group, "state")].shape[:-1]
        entry = groups.setdefault(net.group, {})
        if net.hidden_key in entry:
            raise ValueError(f"two networks write the hidden state {(net.group, net.hidden_key)}")
        entry[net.hidden_key] = Unbounded(shape=(*shape, net.hidden), dtype=torch.float32, device=env.device)
    if not groups:
        raise ValueError("none of the networks is recurrent (gru=False): no primer needed")
    spec = Composite(
        {g: Composite(entries, shape=obs_spec[(g, "state")].shape[:-1], device=env.device)
         for g, entries in groups.items()},
        shape=env.batch_size, device=env.device,
    )
    return TensorDictPrimer(spec, default_value=0.0)


def make_recurrent_transform(env, *nets) -> Compose:
    """``Compose(InitTracker(), hidden_primer(env, *nets))``, to append to ``TransformedEnv(env, ...)``."""
    return Compose(InitTracker(), hidden_primer(env, *nets))
