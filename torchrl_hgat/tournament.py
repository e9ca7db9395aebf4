"""Cross-play of predator and prey policies on predator–prey (paper Table 3).

Each side is a checkpoint (``PATH`` or ``LABEL=PATH``; its network of that group is loaded) or a built-in
policy: ``random`` or ``heuristic`` (chase-nearest predators, flee-nearest prey). Every predator policy plays
every prey policy for ``episodes`` episodes; the table holds the mean ± std of the score S (eq. 8), the result
also the fraction of prey caught by the episode's end.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import torch
from tensordict.nn import TensorDictSequential

from .algorithms import get_algorithm
from .bookkeeping import Estimate
from .checkpoint import checkpoint_config, load_checkpoint, load_networks
from .config import parse_overrides
from .config.env import PredatorPreyConfig
from .environment import make_env
from .evaluation import evaluate
from .heuristics import RandomPolicy, predator_prey_heuristic
from .plots import score_heatmap

BUILTINS = ("random", "heuristic")


def parse_side(spec: str) -> tuple[str, str]:
    """``(label, source)`` of ``LABEL=PATH``, ``PATH`` (label: the file's stem) or a built-in name."""
    if spec in BUILTINS:
        return spec, spec
    label, sep, path = spec.partition("=")
    if not sep:
        label, path = Path(spec).stem, spec
    if not Path(path).is_file():
        raise ValueError(f"{path!r} is neither a checkpoint file nor a built-in policy {BUILTINS}")
    return label, path


class Side:
    """One side's policy for ``group``: a checkpoint's network under its algorithm's acting policy (at
    ``epsilon``) or a built-in. ``modules`` are the TensorDict modules whose recurrent state the env carries,
    ``transforms(base env)`` what else its network reads."""

    def __init__(self, source: str, group: str, env_cfg: PredatorPreyConfig, epsilon: float):
        self.group, self.modules, self.transforms = group, [], lambda base: []
        if source == "random":
            self.make = lambda: RandomPolicy(group, generator=torch.Generator().manual_seed(0))
        elif source == "heuristic":
            self.make = lambda: predator_prey_heuristic(group, env_cfg)
        else:
            state = load_checkpoint(source)
            if checkpoint_config(state).env.name != "predator_prey":
                raise ValueError(f"checkpoint {source!r} was not trained on predator_prey")
            algorithm = get_algorithm(checkpoint_config(state))
            nets = load_networks(state, env_cfg.make(num_envs=1), groups=[group])
            for net in nets.values():
                net.eval()
            self.modules = algorithm.env_modules(nets[group])
            self.transforms = lambda base: algorithm.env_transforms(base, [group])
            self.make = lambda: algorithm.policy(nets, epsilon)


def play(predator: Side, prey: Side, env_cfg: PredatorPreyConfig, episodes: int, seed: int, chunk: int = 64,
         progress: bool | str = False) -> dict:
    """``{metric: {"mean", "std", "n"}}`` (``score``, ``caught``) of ``episodes`` episodes of ``predator`` against
    ``prey``, ``chunk`` worlds at a time (``progress``: a progress bar, as :func:`evaluate` shows it)."""
    return evaluate(lambda n, s: make_env(env_cfg, predator.modules + prey.modules, num_envs=n, seed=seed + s,
                                          extra_transforms=[predator.transforms, prey.transforms]),
                    lambda env: TensorDictSequential(predator.make(), prey.make()), episodes, chunk=chunk, seed=seed,
                    progress=progress)


def tournament(predators: list[str], prey: list[str], episodes: int, epsilon: float = 0.0,
               env_overrides: list[str] = (), seed: int = 2000, chunk: int = 64, progress: bool = False,
               clock=time.monotonic) -> dict:
    """``{"scores": {pred_label: {prey_label: {"mean","std","n"}}}, "caught": (the same layout), ...}`` for every
    pair: the score S and the fraction of prey caught (``chunk`` worlds at a time: fewer for large worlds; the
    figures do not depend on it only where ``episodes <= chunk``). ``progress``: a progress bar per pair; after
    the first pair the time the rest take is said on stderr (:class:`~torchrl_hgat.bookkeeping.Estimate`, its
    ``clock``)."""
    env_cfg = parse_overrides(["env=predator_prey", *env_overrides], once=True).env
    pred_sides = {label: Side(src, "predator", env_cfg, epsilon) for label, src in map(parse_side, predators)}
    prey_sides = {label: Side(src, "prey", env_cfg, epsilon) for label, src in map(parse_side, prey)}
    pairs = len(pred_sides) * len(prey_sides)
    estimate = Estimate(pairs, "pair", f"cross-play of {pairs} pairs", clock=clock)
    estimate.update(0)
    played = {p: {} for p in pred_sides}
    for p, ps in pred_sides.items():
        for q, qs in prey_sides.items():
            played[p][q] = play(ps, qs, env_cfg, episodes, seed, chunk, progress and f"{p} v {q}")
            estimate.update(sum(map(len, played.values())))
    tables = {key: {p: {q: metrics[metric] for q, metrics in row.items()} for p, row in played.items()}
              for key, metric in (("scores", "score"), ("caught", "caught"))}
    return {**tables, "episodes": episodes, "epsilon": epsilon, "env": vars(env_cfg),
            "predators": dict(map(parse_side, predators)), "prey": dict(map(parse_side, prey))}


def markdown(result: dict) -> str:
    """The score table in the layout of paper Table 3 (predators in rows, prey in columns), then the same table of
    the fraction of prey caught by the episode's end."""
    def table(cells: dict) -> list[str]:
        prey = list(next(iter(cells.values())))
        lines = ["| predator \\ prey | " + " | ".join(prey) + " |", "|---" * (len(prey) + 1) + "|"]
        for p, row in cells.items():
            lines.append(f"| {p} | " + " | ".join(f"{row[q]['mean']:.3f} ± {row[q]['std']:.3f}" for q in prey) + " |")
        return lines

    return "\n".join(["Score S (mean ± std over episodes):", "", *table(result["scores"]), "",
                      "Fraction of the prey caught by the episode's end:", "", *table(result["caught"])]) + "\n"


def write(result: dict, out) -> dict[str, Path]:
    """``out`` as JSON, plus ``.md`` (table) and ``.png`` (heatmap) beside it."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=2))
    md = out.with_suffix(".md")
    md.write_text(markdown(result))
    return {"json": out, "markdown": md, "heatmap": score_heatmap(result, out.with_suffix(".png"))}
