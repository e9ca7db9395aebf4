"""Plots of training runs and evaluations (PNG, matplotlib Agg)."""
from __future__ import annotations

import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def save_figure(fig, out) -> Path:
    """Write ``fig`` to ``out`` (folders made as needed), close it and return the path."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def read_history(path) -> list[dict]:
    """Rows of a run's ``history.jsonl``."""
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def plot_training(histories: dict[str, list[dict]], out: str | Path, keys=None, x: str = "frames") -> Path:
    """One panel per episode statistic (return, coverage, ...) against ``x`` ("frames" or "seconds").

    ``histories``: ``{label: rows}``, several runs drawn on the same axes (e.g. fp32 vs bf16).
    """
    if keys is None:
        keys = sorted({k for rows in histories.values() for r in rows for k in r
                       if k.startswith("episode/") and k != "episode/count"})
    fig, axes = plt.subplots(1, len(keys), figsize=(4 * len(keys), 3.2), squeeze=False)
    for ax, key in zip(axes[0], keys):
        for label, rows in histories.items():
            pts = [(r[x], r[key]) for r in rows if key in r]
            if pts:
                ax.plot(*zip(*pts), label=label)
        ax.set_title(key.split("/")[-1])
        ax.set_xlabel("frames" if x == "frames" else "wall-clock (s)")
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, out)


def plot_metric_bars(results: dict[str, dict], out: str | Path, title: str = "") -> Path:
    """Grouped bars of mean ± std per metric; ``results``: ``{policy: {metric: {"mean", "std"}}}``."""
    metrics = list(next(iter(results.values())))
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(metrics) * max(1, len(results)) / 2, 3.4))
    width = 0.8 / len(results)
    for i, (label, res) in enumerate(results.items()):
        xs = [m + i * width for m in range(len(metrics))]
        ax.bar(xs, [res[k]["mean"] for k in metrics], width, yerr=[res[k]["std"] for k in metrics], label=label,
               capsize=3)
    ax.set_xticks([m + 0.4 - width / 2 for m in range(len(metrics))], metrics)
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    ax.set_title(title)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, out)
