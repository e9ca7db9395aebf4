"""Every figure of torchrl_hgat: training curves, evaluation bars, the tournament heatmap, attention, episode GIFs.

Figures are ``matplotlib.figure.Figure`` on an Agg canvas, never pyplot, so importing or drawing leaves the
user's matplotlib backend alone. The envs' raw frames (``env.render()``) are drawn by ``torchrl_hgat.envs.render``.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Callable, Sequence

import imageio.v2 as imageio
import numpy as np
import torch
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, MaxNLocator
from tensordict import TensorDictBase
from torchrl.envs.utils import step_mdp

__all__ = ["read_history", "save_figure", "plot_training", "plot_metric_bars", "score_heatmap", "plot_attention",
           "save_gif", "rollout_gif"]

_MARKERS = ("o", "s", "^", "D", "v", "P")
_COLOURS = ("tab:blue", "tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown")


def _figure(figsize) -> Figure:
    """A figure of ``figsize`` inches on its own Agg canvas."""
    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def _short_number(value: float, _pos=None) -> str:
    """Tick label: 320000 -> 320K, 1500000 -> 1.5M."""
    for scale, suffix in ((1e6, "M"), (1e3, "K")):
        if abs(value) >= scale:
            return f"{value / scale:.3g}{suffix}"
    return f"{value:g}"


def save_figure(fig, out, dpi: int = 110) -> Path:
    """Write ``fig`` to ``out`` (format from the suffix, folders made as needed) and return the path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi)
    return out


def read_history(path) -> list[dict]:
    """Rows of a run's ``history.jsonl``."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


#: the episode metrics of which less is better (the others: more)
LOWER_IS_BETTER = ("energy",)


def axis_label(key: str) -> str:
    """The y-axis label of a history key: ``"episode/energy"`` -> ``"energy (lower is better)"``,
    ``"episode/uav_return"`` -> ``"uav return (mean over episodes)"``, another metric -> its name."""
    name = key.split("/")[-1]
    if name.endswith("_return"):
        return f"{name[:-len('_return')]} return (mean over episodes)"
    return f"{name} (lower is better)" if name in LOWER_IS_BETTER else name


def plot_training(histories: dict[str, list[dict]], out: str | Path, keys=None, x: str = "frames") -> Path:
    """One panel per episode statistic (return, coverage, ...) against ``x`` ("frames" or "seconds").

    ``histories``: ``{label: rows}``, several runs drawn on the same axes (e.g. fp32 vs bf16).
    """
    if keys is None:
        keys = sorted({k for rows in histories.values() for r in rows for k in r
                       if k.startswith("episode/") and k != "episode/count"})
    fig = _figure((4 * len(keys), 3.2))
    axes = fig.subplots(1, len(keys), squeeze=False)
    for ax, key in zip(axes[0], keys):
        for label, rows in histories.items():
            pts = [(r[x], r[key]) for r in rows if key in r]
            if pts:  # markers where a line alone would not show (a run of one or a few batches)
                ax.plot(*zip(*pts), label=label, marker="o" if len(pts) < 20 else None, markersize=3)
        ax.set_title(key.split("/")[-1])
        ax.set_xlabel("frames" if x == "frames" else "wall-clock (s)")
        ax.set_ylabel(axis_label(key))
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.xaxis.set_major_formatter(FuncFormatter(_short_number))
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)


def plot_metric_bars(results: dict[str, dict], out: str | Path, title: str = "") -> Path:
    """Grouped bars of mean ± std per metric; ``results``: ``{policy: {metric: {"mean", "std"}}}``."""
    metrics = list(next(iter(results.values())))
    fig = _figure((1.8 + 1.6 * len(metrics) * max(1, len(results)) / 2, 3.4))
    ax = fig.subplots()
    width = 0.8 / len(results)
    for i, (label, res) in enumerate(results.items()):
        xs = [m + i * width for m in range(len(metrics))]
        ax.bar(xs, [res[k]["mean"] for k in metrics], width, yerr=[res[k]["std"] for k in metrics], label=label,
               capsize=3)
    ax.set_xticks([m + 0.4 - width / 2 for m in range(len(metrics))],
                  [f"{m}\n(lower is better)" if m in LOWER_IS_BETTER else m for m in metrics])
    ax.set_ylabel("mean ± std over episodes")
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out)


def score_heatmap(result: dict, path) -> Path:
    """Heatmap of a tournament ``result``'s mean scores: predators in rows, prey in columns, values written in."""
    scores = result["scores"]
    preds, prey = list(scores), list(next(iter(scores.values())))
    values = [[scores[p][q]["mean"] for q in prey] for p in preds]
    fig = _figure((1.8 + 1.3 * len(prey), 1.2 + 0.8 * len(preds)))
    ax = fig.subplots()
    im = ax.imshow(values, cmap="viridis", vmin=0, vmax=max(1e-6, max(max(r) for r in values)))
    ax.set_xticks(range(len(prey)), prey, rotation=30, ha="right")
    ax.set_yticks(range(len(preds)), preds)
    ax.set_xlabel("prey")
    ax.set_ylabel("predator")
    for i, row in enumerate(values):
        for j, v in enumerate(row):
            ax.text(j, i, f"{v:.3f}", ha="center", va="center", color="w" if v < 0.6 * im.norm.vmax else "k")
    fig.colorbar(im, ax=ax, label="score S")
    ax.set_title(f"predator–prey score ({result['episodes']} episodes each)")
    fig.tight_layout()
    return save_figure(fig, path)


def _draw_attention(ax, positions: dict, weights: dict, agent_pos, title: str, area_size: float | None) -> None:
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
    fig = _figure((6 * max(len(panels), 1), 6))
    axes = fig.subplots(1, max(len(panels), 1), squeeze=False)
    for ax, (weights, title) in zip(axes[0], panels):
        _draw_attention(ax, positions, weights, agent_pos, title, area_size)
    if not panels:
        _draw_attention(axes[0][0], positions, {}, agent_pos, f"{a} {agent}: no attention layers", area_size)
    fig.tight_layout()
    return save_figure(fig, path, dpi=100)


def save_gif(frames: Sequence[np.ndarray], path, fps: float = 10) -> None:
    """Write ``frames`` (each ``uint8 [H, W, 3]``, same shape) as a looping GIF at ``fps``."""
    if len(frames) == 0:
        raise ValueError("save_gif needs at least one frame, got 0")
    imageio.mimsave(path, [np.asarray(f, dtype=np.uint8) for f in frames],
                    duration=1000.0 / fps, loop=0)


def rollout_gif(env, policy: Callable | None, path, max_steps: int | None = None, fps: float = 10) -> list:
    """Roll ``env`` out with ``policy`` (random actions if None), save world 0 as a GIF at ``path``.

    Frames: the reset state, then one per step until world 0's episode is done or ``max_steps``
    (default: the env's ``episode_length``) steps have run. ``env.render()`` must draw world 0's
    current state. A plain loop rather than ``env.rollout(callback=...)``, whose callback skips
    the last step. Returns the frames (``uint8 [H, W, 3]`` each); where the env has ``render_legend(width)``
    (UAV recon, predator–prey), the GIF's frames carry that legend of their marks underneath.
    """
    steps = int(max_steps if max_steps is not None else env.episode_length)
    td = env.reset()
    frames = [env.render()]
    for _ in range(steps):
        td = policy(td) if policy is not None else env.rand_action(td)
        td = env.step(td)
        frames.append(env.render())
        if bool(td.get(("next", "done")).reshape(td.batch_size[0], -1)[0].any()):
            break
        td = step_mdp(td)
    legend = getattr(getattr(env, "base_env", env), "render_legend", None)
    if legend is not None:
        strip = legend(frames[0].shape[1])
        save_gif([np.concatenate([f, strip], axis=0) for f in frames], path, fps=fps)
    else:
        save_gif(frames, path, fps=fps)
    return frames
