"""The aggregator: per point (a run's overrides without its seed), mean ± std over seeds of the evaluation
metrics and of the training history, ranked by a metric; written as JSON, markdown and PNGs."""
from __future__ import annotations

import json
from pathlib import Path

from .evaluate import eval_path
from .launch import read_json
from .plan import Run


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def _std(values: list[float]) -> float:
    """Population std (over the seeds, as ``torchrl-hgat reproduce`` reports it); 0 for one value."""
    mu = _mean(values)
    return (sum((v - mu) ** 2 for v in values) / len(values)) ** 0.5


def _counters(folder: Path) -> dict | None:
    """A run's ``frames`` and ``train_seconds``: its ``summary.json`` counters, else its ``history.jsonl``'s last
    row (a committed result folder keeps the history only); None where it has neither."""
    from ..plots import read_history

    summary = read_json(folder / "summary.json")
    if summary is not None and "counters" in summary:
        return summary["counters"]
    rows = read_history(folder / "history.jsonl") if (folder / "history.jsonl").exists() else []
    return {"frames": rows[-1]["frames"], "train_seconds": rows[-1]["seconds"]} if rows else None


def aggregate(runs: list[Run], out, epsilons, rank: str, ascending: bool = False) -> list[dict]:
    """One entry per point, best first by ``rank``'s mean at ``epsilons[0]`` (highest first unless
    ``ascending``; points without that figure last, ``"rank": None``)::

        {"rank", "point", "overrides", "runs", "seeds", "frames", "train_seconds",
         "evaluations": {"0.3": {metric: {"mean", "std", "values", "seeds", "episodes"}}}}

    ``values`` are the runs' means over their evaluation episodes (``<out>/evals/RUN_epsE.json``), in seed order;
    ``mean`` and ``std`` are taken over them. ``frames`` and ``train_seconds`` are the means of the runs'
    counters (:func:`_counters`).
    """
    points: dict[str, list[Run]] = {}
    for run in runs:
        points.setdefault(run.point, []).append(run)
    table = []
    for point, members in points.items():
        evaluations = {}
        for eps in epsilons:
            found = [(run, read_json(eval_path(run, out, eps))) for run in members]
            found = [(run, data) for run, data in found if data is not None]
            if not found:
                continue
            evaluations[f"{eps:g}"] = {
                m: {"mean": _mean(v), "std": _std(v), "values": v, "seeds": [run.seed for run, _ in found],
                    "episodes": found[0][1]["metrics"][m]["n"]}
                for m in found[0][1]["metrics"] for v in [[data["metrics"][m]["mean"] for _, data in found]]}
        counters = [c for run in members if (c := _counters(run.folder(out)))]
        table.append({"point": point, "overrides": list(members[0].overrides), "runs": [r.name for r in members],
                      "seeds": [r.seed for r in members], "evaluations": evaluations,
                      "frames": _mean([c["frames"] for c in counters]) if counters else None,
                      "train_seconds": _mean([c["train_seconds"] for c in counters]) if counters else None})

    def score(entry: dict):
        e = entry["evaluations"].get(f"{epsilons[0]:g}", {}).get(rank)
        return (e is None, 0.0 if e is None else (e["mean"] if ascending else -e["mean"]))

    table.sort(key=score)
    for i, entry in enumerate(table):
        entry["rank"] = None if score(entry)[0] else i + 1
    return table


def mean_history(paths) -> list[dict]:
    """Rows ``{"frames", "seconds", "episode/<metric>", ...}`` averaged over the runs' ``history.jsonl`` at each
    frame count (over the runs that logged it there; a row a resumed run logged twice counts once, its last)."""
    from ..plots import read_history

    runs = [{row["frames"]: row for row in read_history(p)} for p in paths if Path(p).exists()]
    rows = []
    for frames in sorted(set().union(*runs)):
        present = [h[frames] for h in runs if frames in h]
        keys = sorted({k for row in present for k in row if k == "seconds" or k.startswith("episode/")})
        rows.append({"frames": frames, **{k: _mean([row[k] for row in present if k in row]) for k in keys}})
    return rows


def varying(table: list[dict]) -> tuple[list[str], dict[str, list[str]]]:
    """The overrides every point shares, and each point's others (its grid values)."""
    common = [o for o in table[0]["overrides"] if all(o in e["overrides"] for e in table)] if table else []
    return common, {e["point"]: [o for o in e["overrides"] if o not in common] for e in table}


def cell(entry: dict | None) -> str:
    """``mean ± std`` over seeds; the mean alone for one seed (its std says nothing)."""
    if entry is None:
        return "–"
    return f"{entry['mean']:.3f}" if len(entry.get("seeds", ())) == 1 else f"{entry['mean']:.3f} ± {entry['std']:.3f}"


def _commands(result: dict) -> list[str]:
    """The markdown lines of the commands that made the sweep: one, or each of several in order."""
    commands = result.get("commands") or [result["command"]]
    if len(commands) == 1:
        return [f"Command: `{commands[0]}`", ""]
    return ["Commands, in order (each trained and evaluated what the ones before it had not):", "",
            *[f"{i}. `{c}`" for i, c in enumerate(commands, 1)], ""]


def markdown(result: dict) -> str:
    """The ranked table of a sweep ``result`` (see :func:`write_results`), one section per epsilon."""
    table, rank = result["points"], result["rank"]
    common, own = varying(table)
    seeds = max((len(e["seeds"]) for e in table), default=0)
    shown = "the mean ± std over seeds of the runs' means" if seeds > 1 else "the run's mean"
    lines = [f"# Sweep: {len(table)} points × {seeds} seed{'s' if seeds != 1 else ''}, ranked by {rank['metric']} at "
             f"epsilon {rank['epsilon']:g} ({'lowest' if rank['ascending'] else 'highest'} first)", "",
             *_commands(result), f"Every run: `{' '.join(common) or '(defaults)'}`. Each cell is "
             f"{shown} over {result['episodes']} seeded evaluation episodes (seed {result['eval_seed']}).", ""]
    for eps in result["epsilons"]:
        metrics = list(dict.fromkeys(m for e in table for m in e["evaluations"].get(f"{eps:g}", {})))
        lines += [f"## epsilon = {eps:g}", "", "| rank | point | " + " | ".join(metrics) + " | seeds | frames | "
                  "train s |", "|---" * (len(metrics) + 5) + "|"]
        for e in table:
            ev = e["evaluations"].get(f"{eps:g}", {})
            cells = [cell(ev.get(m)) for m in metrics]
            n = len(next(iter(ev.values()))["seeds"]) if ev else 0
            lines.append(f"| {e['rank'] or '–'} | `{' '.join(own[e['point']]) or e['point']}` | " + " | ".join(cells)
                         + f" | {n} | {e['frames'] or 0:.0f} | {e['train_seconds'] or 0:.0f} |")
        lines.append("")
    lines += ["## Training curves (mean over seeds, at the training epsilon)", "",
              "![frames](curves_frames.png)", "", "![seconds](curves_seconds.png)", ""]
    if result["failed"]:
        lines += ["## Failed", ""] + [f"- {name}: {why}" for name, why in result["failed"].items()] + [""]
    return "\n".join(lines)


def write_results(result: dict, out) -> dict[str, Path]:
    """``<out>/sweep.json`` (``result``), ``sweep.md`` (:func:`markdown`) and the training curves of each point
    against frames and against training seconds (``curves_frames.png``, ``curves_seconds.png``)."""
    from ..plots import plot_training

    out = Path(out)
    paths = {"json": out / "sweep.json", "markdown": out / "sweep.md"}
    paths["json"].write_text(json.dumps(result, indent=2))
    paths["markdown"].write_text(markdown(result))
    _, own = varying(result["points"])
    histories = {" ".join(own[e["point"]]) or e["point"]: mean_history([out / "runs" / name / "history.jsonl"
                                                                       for name in e["runs"]])
                 for e in result["points"]}
    histories = {label: rows for label, rows in histories.items() if rows}
    if histories:
        for x in ("frames", "seconds"):
            paths[f"curves_{x}"] = plot_training(histories, out / f"curves_{x}.png", x=x)
    return paths
