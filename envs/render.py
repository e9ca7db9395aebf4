"""Drawing of one world of UAV recon or predator–prey as an RGB array (what the envs' ``render()`` returns).

Pure functions on numpy arrays (matplotlib's Agg canvas, no pyplot state, no env import):
``pos`` arrays are ``[k, 2]`` world coordinates, flags are bool ``[k]``, the area is
``[0, area_size]²``, and every frame is ``uint8 [size, size, 3]``. Writing frames to files
(``save_gif``, ``rollout_gif``) lives in :mod:`torchrl_hgat.plots`.
"""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import EllipseCollection
from matplotlib.figure import Figure

__all__ = ["render_uav_recon", "render_predator_prey", "legend_strip", "UAV_RECON_LEGEND", "PREDATOR_PREY_LEGEND"]

_DPI = 100


def _canvas(area_size: float, size: int, title: str | None):
    """A square Agg figure of ``size``×``size`` pixels whose axes span the area."""
    fig = Figure(figsize=(size / _DPI, size / _DPI), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)
    top = 0.93 if title else 0.98
    ax = fig.add_axes((0.02, 0.02, 0.96, top - 0.02))
    ax.set_xlim(0.0, area_size)
    ax.set_ylim(0.0, area_size)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_facecolor("#f7f7f2")
    if title:
        fig.text(0.5, 0.965, title, ha="center", va="center", fontsize=10)
    return fig, canvas, ax


def _circles(ax, pos: np.ndarray, radius: float, face, edge, alpha: float, lw: float = 0.8) -> None:
    """Discs of world radius ``radius`` centred at ``pos`` [k, 2]."""
    if len(pos) == 0:
        return
    d = np.full(len(pos), 2.0 * radius)
    ax.add_collection(
        EllipseCollection(
            d, d, np.zeros(len(pos)), units="xy", offsets=pos, offset_transform=ax.transData,
            facecolors=face, edgecolors=edge, alpha=alpha, linewidths=lw,
        )
    )


def _to_rgb(canvas: FigureCanvasAgg) -> np.ndarray:
    canvas.draw()
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()


def _as_pos(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).reshape(-1, 2)


def _as_flag(x, k: int) -> np.ndarray:
    f = np.asarray(x, dtype=bool).reshape(-1)
    if f.shape[0] != k:
        raise ValueError(f"flag array has {f.shape[0]} entries, expected {k} (one per position)")
    return f


def render_uav_recon(
    uav_pos, poi_pos, poi_covered, area_size: float, recon_range: float, comm_range: float,
    size: int = 480, title: str | None = None,
) -> np.ndarray:
    """One UAV-recon world as ``uint8 [size, size, 3]``.

    uav_pos [N, 2]; poi_pos [n, 2]; poi_covered bool [n] (covered at this instant).
    UAVs are blue triangles with a recon disc and a fainter communication circle; covered
    PoIs are green dots, uncovered ones grey crosses.
    """
    uav, poi = _as_pos(uav_pos), _as_pos(poi_pos)
    cov = _as_flag(poi_covered, len(poi))
    fig, canvas, ax = _canvas(area_size, size, title)
    _circles(ax, uav, comm_range, "none", "#6a8fd0", 0.35, lw=0.6)
    _circles(ax, uav, recon_range, "#9cc3ff", "#2f5fb3", 0.45)
    if (~cov).any():
        ax.scatter(poi[~cov, 0], poi[~cov, 1], s=14, marker="x", c="#8a8a8a", linewidths=1.0)
    if cov.any():
        ax.scatter(poi[cov, 0], poi[cov, 1], s=16, marker="o", c="#1c9e3a")
    if len(uav):
        ax.scatter(uav[:, 0], uav[:, 1], s=40, marker="^", c="#1f3f8f", zorder=3)
    return _to_rgb(canvas)


def render_predator_prey(
    predator_pos, prey_pos, prey_alive, area_size: float, attack_range: float,
    size: int = 480, title: str | None = None,
) -> np.ndarray:
    """One predator–prey world as ``uint8 [size, size, 3]``.

    predator_pos [Np, 2]; prey_pos [Nq, 2]; prey_alive bool [Nq]. Predators are red dots with
    their attack disc, live prey green dots, eliminated prey black crosses.
    """
    pred, prey = _as_pos(predator_pos), _as_pos(prey_pos)
    alive = _as_flag(prey_alive, len(prey))
    fig, canvas, ax = _canvas(area_size, size, title)
    _circles(ax, pred, attack_range, "#ffb3a7", "#c0392b", 0.4)
    if alive.any():
        ax.scatter(prey[alive, 0], prey[alive, 1], s=40, marker="o", c="#1c9e3a", zorder=3)
    if (~alive).any():
        ax.scatter(prey[~alive, 0], prey[~alive, 1], s=50, marker="X", c="#222222", zorder=3)
    if len(pred):
        ax.scatter(pred[:, 0], pred[:, 1], s=50, marker="o", c="#c0392b", zorder=4)
    return _to_rgb(canvas)



#: what a UAV-recon frame's marks mean: ``(label, marker, face, edge)`` (marker "disc" / "ring": a range)
UAV_RECON_LEGEND = (("UAV", "^", "#1f3f8f", "#1f3f8f"), ("recon range", "disc", "#9cc3ff", "#2f5fb3"),
                    ("comm. range", "ring", "none", "#6a8fd0"), ("PoI covered", "o", "#1c9e3a", "#1c9e3a"),
                    ("PoI uncovered", "x", "#8a8a8a", "#8a8a8a"))
#: what a predator–prey frame's marks mean
PREDATOR_PREY_LEGEND = (("predator", "o", "#c0392b", "#c0392b"), ("attack range", "disc", "#ffb3a7", "#c0392b"),
                        ("prey", "o", "#1c9e3a", "#1c9e3a"), ("prey caught", "X", "#222222", "#222222"))


def legend_strip(entries, width: int = 480, height: int = 44) -> np.ndarray:
    """A ``uint8 [height, width, 3]`` strip naming each mark of a frame (``entries``: e.g.
    :data:`UAV_RECON_LEGEND`), to put under the frames of a GIF."""
    from matplotlib.lines import Line2D
    from matplotlib.patches import Circle

    fig = Figure(figsize=(width / _DPI, height / _DPI), dpi=_DPI)
    canvas = FigureCanvasAgg(fig)
    handles = []
    for label, marker, face, edge in entries:
        if marker in ("disc", "ring"):
            handles.append(Circle((0, 0), 1, facecolor=face, edgecolor=edge, alpha=0.6, label=label))
        else:
            handles.append(Line2D([], [], ls="none", marker=marker, markersize=6, color=face, label=label))
    fig.legend(handles=handles, loc="center", ncol=min(len(handles), 3), fontsize=7, frameon=False,
               handlelength=1.2, columnspacing=1.0)
    return _to_rgb(canvas)
