"""PNG of one world with a chosen agent's attention over what it observes and what it hears."""
from __future__ import annotations

from pathlib import Path

import torch
from matplotlib.figure import Figure
from tensordict import TensorDictBase

_MARKERS = ("o", "s", "^", "D", "v", "P")
_COLOURS = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown")


def _draw(ax, positions: dict, weights: dict, agent_pos, title: str, area_size: float | None) -> None:
    """Entities as markers; an edge from the agent to every entity it attends to, width/alpha ~ weight."""
    for k, (g, pos) in enumerate(positions.items()):
        ax.scatter(pos[:, 0], pos[:, 1], s=14, marker=_MARKERS[k % len(_MARKERS)],
                   color=_COLOURS[k % len(_COLOURS)], alpha=0.35, label=g)
    for k, (g, w) in enumerate(weights.items()):
        pos = positions[g]
        for j in torch.nonzero(w > 0).flatten().tolist():
            wj = float(w[j])
            ax.plot([agent_pos[0], pos[j, 0]], [agent_pos[1], pos[j, 1]], color=_COLOURS[k % len(_COLOURS)],
                    linewidth=0.5 + 4.0 * wj, alpha=0.3 + 0.7 * wj)
            ax.annotate(f"{wj:.2f}", (float(pos[j, 0]), float(pos[j, 1])), fontsize=7,
                        xytext=(3, 3), textcoords="offset points")
    ax.scatter([agent_pos[0]], [agent_pos[1]], s=160, marker="*", color="black", zorder=5, label="agent")
    if area_size is not None:
        ax.set_xlim(0, area_size)
        ax.set_ylim(0, area_size)
    ax.set_aspect("equal")
    ax.set_title(title, fontsize=9)
    ax.legend(loc="upper right", fontsize=7)


def plot_attention(
    net,
    tensordict: TensorDictBase,
    path: str | Path,
    agent: int = 0,
    world: int = 0,
    hop: int = 0,
    area_size: float | None = None,
) -> Path:
    """Save a PNG of world ``world`` of ``tensordict`` (batch ``[B]``) with agent ``agent`` of ``net.group``.

    Left: its observation attention (mean over heads) over each observed group; right: its
    communication attention at hop ``hop`` over the agents it hears (omitted when ``net`` has no
    communication). Positions are ``state[..., :2]``. Returns the path.
    """
    attention = net.attention(tensordict)
    a = net.group
    positions = {g: tensordict.get((g, "state"))[world, :, :2].detach().cpu() for g in net.core.entity_groups}
    agent_pos = positions[a][agent]
    panels = []
    if attention["obs"]:
        obs = {g: w[world].mean(0)[agent].cpu() for g, w in attention["obs"].items()}
        panels.append((obs, f"{a} {agent}: observation attention (mean of heads)"))
    if attention["comm"]:
        comm = {a: attention["comm"][hop][world].mean(0)[agent].cpu()}
        panels.append((comm, f"{a} {agent}: communication attention, hop {hop + 1}"))
    fig = Figure(figsize=(6 * max(len(panels), 1), 6))
    axes = fig.subplots(1, max(len(panels), 1), squeeze=False)
    for ax, (weights, title) in zip(axes[0], panels):
        _draw(ax, positions, weights, agent_pos, title, area_size)
    if not panels:
        _draw(axes[0][0], positions, {}, agent_pos, f"{a} {agent}: no attention layers", area_size)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path
