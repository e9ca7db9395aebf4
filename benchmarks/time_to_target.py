"""Which setting learns more per CPU-second? Training seconds to a coverage target and coverage at a given
training time, each setting as a ratio against the first (the recipe) trained in the same window on this machine.

    python -m benchmarks.time_to_target --out benchmarks/results/time_to_target --runs runs/time_to_target \\
        --set env=uav_recon_drgn --set model.dtype=fp32 --minutes 20 --snapshot-minutes 2 --mode pairs \\
        --setting recipe= --setting bigbatch=training.batch_size=512,training.updates_per_batch=32 \\
        --setting hidden128=model.hidden=128 --episodes 32 --epsilons 0.3 0 --targets 0.40 0.45 0.48 \\
        --at-seconds 600 1200

Settings are named override lists, ``--setting NAME=KEY=VALUE,KEY=VALUE`` (``NAME=`` alone: the defaults); the
first is the reference. ``--set`` items go into every setting (a setting's own items win). Every run trains with
one torch thread (``training.threads=1``) for ``--minutes`` training minutes (``training.time_limit_minutes``,
with ``training.total_frames`` large), keeps ``checkpoint_<M>min.pt`` every ``--snapshot-minutes``
(``training.snapshot_minutes``: at most one per batch, so a batch longer than that skips one; with the final
``checkpoint.pt``, these are the run's snapshots), writes ``checkpoint.pt`` after every batch
(``training.checkpoint_every=1``, so an interrupted run resumes near where it stopped) and skips the
end-of-training evaluation. The runs are grouped:

- ``--mode pairs`` (default): one group per other setting, ``[reference, setting]``, the reference trained anew in
  each group, so every ratio is against a reference that shared the window (and the spread of the reference's
  figures over the groups shows the machine's noise);
- ``--mode together``: one group of every setting.

A group's runs train side by side, ``--workers`` processes at a time (the sweep launcher,
``torchrl_hgat.experiments.launch.train_runs``: finished runs skipped, interrupted ones resumed); only AFTER the
group's training, every snapshot is evaluated (``torchrl-hgat evaluate --checkpoint``, through
``torchrl_hgat.experiments.evaluate.evaluate_cases``, ``--workers`` at a time; an existing JSON is skipped) on
``--episodes`` seeded episodes (seed ``--eval-seed``) at each of ``--epsilons``. Then the results are rewritten
from every group evaluated so far, and the next group trains. Rerunning the same command resumes; with
``--report`` it only rewrites the results from what ``--runs`` holds (nothing trains or evaluates: safe beside a
study under way). Run it from the repository root: the runs (``python -m torchrl_hgat`` subprocesses) then train
with the same ``torchrl_hgat`` as this process, whose folder the JSON records.

The analysis (:func:`seconds_to_target`, :func:`value_at`, :func:`ratio`) reads each run's curve: the evaluated
``--metric`` of each snapshot against the training seconds its checkpoint recorded (``counters.train_seconds``:
collection and updates, checkpoint writing excluded). Interpolation rule: linear between consecutive snapshots.
The seconds to a target are those of the first crossing, ``s0 + (target - v0) / (v1 - v0) * (s1 - s0)`` between
the last snapshot below the target and the first at or above it (the first snapshot's own seconds if it already
meets the target: the curve is not extrapolated back to 0 s), None if no snapshot reaches it. The value at ``t``
seconds is interpolated between the snapshots around ``t``, None outside the first and last snapshot's seconds.
Ratios are ``setting / reference`` of the same group and seed: for seconds, < 1 is faster; for values, > 1 is
better; None where either side is None (never reached) or the reference is 0.

Run folders (checkpoints, history.jsonl, evaluation JSONs) go under ``--runs`` (keep it outside the repository);
``--out`` gets ``time_to_target.json`` (the command; the machine block of ``benchmarks.common.machine``: ``lscpu``
model name, cores, load averages at the start and end, torch/torchrl/tensordict versions; each group's load while
it trained; every curve and figure), ``time_to_target.md`` (the tables) and
``time_to_target_<env>.png`` (the metric against training seconds, one line per run, one panel per epsilon, one
PNG per env). Test: tests/test_time_to_target.py.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import sys
import time
from pathlib import Path

from torchrl_hgat.config import ConfigError, parse_overrides

#: keys the benchmark sets itself (from its options) for every run, so a setting may not set them
OWN_KEYS = ("training.time_limit_minutes", "training.snapshot_minutes", "training.checkpoint_every",
            "training.eval_episodes")
MODES = ("pairs", "together")
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
#: the start of an override item: ``section.key=`` or ``section=`` (a variant, ``env=uav_recon_drgn``)
KEY = re.compile(r"^\s*(env|algo|model|critic_model|training|collector)(\.[A-Za-z_][A-Za-z0-9_]*)?\s*=")


# ---------------------------------------------------------------- analysis (pure: curves are [(seconds, value)])

def seconds_to_target(curve, target: float) -> float | None:
    """Training seconds at which ``curve`` (``[(seconds, value), ...]``, seconds increasing) first reaches
    ``target``: linear between the last point below it and the first at or above it; the first point's seconds
    where that point already meets it; None where no point reaches it."""
    previous = None
    for seconds, value in curve:
        if value >= target:
            if previous is None:
                return float(seconds)
            s0, v0 = previous
            return s0 + (target - v0) / (value - v0) * (seconds - s0)
        previous = (seconds, value)
    return None


def value_at(curve, seconds: float) -> float | None:
    """``curve``'s value at ``seconds``, linear between the points around it; None before the first point or after
    the last (no extrapolation)."""
    if not curve or seconds < curve[0][0] or seconds > curve[-1][0]:
        return None
    for (s0, v0), (s1, v1) in zip(curve, curve[1:]):
        if s0 <= seconds <= s1:
            return v0 if s1 == s0 else v0 + (seconds - s0) / (s1 - s0) * (v1 - v0)
    return float(curve[0][1])  # a curve of one point, at exactly ``seconds``


def ratio(value: float | None, reference: float | None) -> float | None:
    """``value / reference``; None where either is None or the reference is 0."""
    if value is None or reference is None or reference == 0:
        return None
    return value / reference


def analyse(curve, targets, at_seconds) -> dict:
    """``{"seconds_to_target": {f"{target:g}": s}, "value_at": {f"{t:g}": v}}`` of one curve."""
    return {"seconds_to_target": {f"{x:g}": seconds_to_target(curve, x) for x in targets},
            "value_at": {f"{t:g}": value_at(curve, t) for t in at_seconds}}


def ratios(figures: dict, reference: dict) -> dict:
    """Each of :func:`analyse`'s figures of a run as a :func:`ratio` against the reference run's."""
    return {kind: {k: ratio(v, reference[kind][k]) for k, v in values.items()} for kind, values in figures.items()}


def seconds_ratio_bound(seconds, reference, last, reference_last) -> list | None:
    """Where only one of two runs reaches a target, the bound its seconds ratio is known to keep:
    ``["<", seconds / reference_last]`` (the reference had not reached it by its last snapshot, at
    ``reference_last`` seconds) or ``[">", last / reference]`` (this run had not by ``last``); None where both or
    neither reach it (or a curve is empty)."""
    if seconds is not None and reference is None and reference_last:
        return ["<", seconds / reference_last]
    if seconds is None and reference is not None and last is not None and reference:
        return [">", last / reference]
    return None


# ---------------------------------------------------------------- command line

def parse_setting(text: str) -> tuple[str, list[str]]:
    """``"big=training.batch_size=512,training.updates_per_batch=32"`` -> ``("big", [two items])``; a piece that does
    not start with ``KEY=`` belongs to the item before it (a value holding commas)."""
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not NAME.match(name):
        raise ConfigError(f"--setting takes NAME=KEY=VALUE,KEY=VALUE,... (NAME: letters, digits, '.', '_', '-'; "
                          f"NAME= for the defaults; KEY: section.field or a variant env|algo|model|critic_model), "
                          f"got {text!r}")
    items: list[str] = []
    for piece in rest.split(",") if rest.strip() else []:
        if KEY.match(piece):
            items.append(piece.strip())
        elif items:
            items[-1] += "," + piece
        else:
            raise ConfigError(f"--setting {name}: {piece!r} is not a KEY=VALUE override (KEY: section.field of "
                              "env|algo|model|critic_model|training|collector, or a variant env=|algo=|model=)")
    return name, items


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--setting", action="append", default=[], metavar="NAME=KEY=VALUE,...",
                   help="a named setting (repeat; the first is the reference; NAME= alone: the defaults)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="an override of every setting")
    p.add_argument("--mode", default="pairs", choices=MODES, help="pairs: [reference, setting] per other setting, "
                   "the reference retrained in each; together: one group of all (default: pairs)")
    p.add_argument("--minutes", type=float, default=20.0, help="training minutes per run (default 20)")
    p.add_argument("--snapshot-minutes", type=float, default=2.0, help="a snapshot every this many training "
                   "minutes (default 2)")
    p.add_argument("--total-frames", type=int, default=100_000_000, help="training.total_frames (large: the time "
                   "limit ends the runs; default 1e8)")
    p.add_argument("--seeds", type=int, nargs="+", default=[0], help="training seeds (default 0)")
    p.add_argument("--workers", type=int, default=2, help="training/evaluation processes at a time (default 2; "
                   "0: in this process, one after the other)")
    p.add_argument("--episodes", type=int, default=32, help="evaluation episodes per snapshot and epsilon")
    p.add_argument("--epsilons", type=float, nargs="+", default=[0.3, 0.0], help="evaluation epsilons")
    p.add_argument("--eval-seed", type=int, default=1000, help="seed of the evaluation episodes (default 1000)")
    p.add_argument("--metric", default="coverage", help="the evaluated episode metric of the curves")
    p.add_argument("--targets", type=float, nargs="+", default=[0.40, 0.45, 0.48], help="metric targets")
    p.add_argument("--at-seconds", type=float, nargs="+", default=[600.0, 1200.0], help="training seconds at "
                   "which the metric is read")
    p.add_argument("--runs", required=True, help="folder of the run folders and evaluations (outside the repo)")
    p.add_argument("--out", required=True, help="folder of time_to_target.json, .md and the PNGs")
    p.add_argument("--report", action="store_true", help="only rewrite the results from what --runs holds")
    return p


def check_args(args) -> None:
    """Refuse bad options in one :class:`ConfigError` line naming the option and what it takes."""
    if len(args.setting) < 2:
        raise ConfigError(f"--setting: give at least 2 (the first is the reference), got {len(args.setting)}")
    for option, value, low in (("--minutes", args.minutes, 0), ("--snapshot-minutes", args.snapshot_minutes, 0),
                               ("--episodes", args.episodes, 0),
                               ("--total-frames", args.total_frames, 0)):
        if not value > low:
            raise ConfigError(f"{option} must be > {low}, got {value}")
    if args.workers < 0:
        raise ConfigError(f"--workers must be >= 0 (0: in this process), got {args.workers}")
    if args.snapshot_minutes > args.minutes:
        raise ConfigError(f"--snapshot-minutes ({args.snapshot_minutes}) must be <= --minutes ({args.minutes})")
    if any(not 0 <= e <= 1 for e in args.epsilons):
        raise ConfigError(f"--epsilons take values in [0, 1], got {args.epsilons}")
    if len(set(args.seeds)) < len(args.seeds) or min(args.seeds) < 0:
        raise ConfigError(f"--seeds takes distinct seeds >= 0, got {args.seeds}")
    if any(t < 0 for t in args.at_seconds):
        raise ConfigError(f"--at-seconds take seconds >= 0, got {args.at_seconds}")
    runs, out = Path(args.runs).resolve(), Path(args.out).resolve()
    if runs == out or out in runs.parents:
        raise ConfigError(f"--runs must be outside --out (run folders stay out of the results), got --runs "
                          f"{args.runs} --out {args.out}")


def plan(args):
    """``(settings, configs, groups)``: ``{name: items}``, ``{name: Config}`` and
    ``[(group name, [Run, ...])]``, every setting's config checked (one :class:`ConfigError` line naming it)."""
    from torchrl_hgat.experiments import Run, metrics_of
    from torchrl_hgat.experiments.plan import check_reserved, override_key
    from torchrl_hgat.train import check_config

    check_reserved(args.set, "--set")
    for item in args.set:
        if not KEY.match(item):
            raise ConfigError(f"--set takes KEY=VALUE items, got {item!r}")
    settings: dict[str, list[str]] = {}
    for text in args.setting:
        name, items = parse_setting(text)
        if name in settings:
            raise ConfigError(f"--setting {name} is given twice")
        check_reserved(items, f"--setting {name}")
        settings[name] = items
    for option, items in [("--set", args.set), *((f"--setting {n}", i) for n, i in settings.items())]:
        own = [o for o in items if override_key(o) in OWN_KEYS]
        if own:
            raise ConfigError(f"{option} cannot set {own}: the benchmark sets {', '.join(OWN_KEYS)} (--minutes, "
                              "--snapshot-minutes)")
    common = [f"training.total_frames={args.total_frames}", f"training.time_limit_minutes={args.minutes!r}",
              f"training.snapshot_minutes={args.snapshot_minutes!r}", "training.checkpoint_every=1",
              "training.eval_episodes=0", *args.set]
    configs, full = {}, {}
    for name, items in settings.items():
        full[name] = tuple([*common, *items])
        try:
            configs[name] = parse_overrides(list(full[name]))
            check_config(configs[name])
        except ValueError as err:
            raise ConfigError(f"--setting {name}: {err}") from None
        metrics = metrics_of(configs[name])
        if args.metric not in metrics:
            raise ConfigError(f"--metric must be one of {metrics} (the metrics of setting {name}'s env "
                              f"{configs[name].env.name}), got {args.metric!r}")
    names = list(settings)
    reference = names[0]
    members = [(f"pair-{n}", [reference, n]) for n in names[1:]] if args.mode == "pairs" else [("all", names)]
    groups = [(group, [Run(f"{group}__{n}__seed-{s}", n, full[n], s) for s in args.seeds for n in these])
              for group, these in members]
    return settings, configs, groups


# ---------------------------------------------------------------- snapshots, evaluations, results

def snapshots(run, runs: Path) -> list[Path]:
    """A run's ``checkpoint_<M>min.pt``, in order of ``M``, then, once the run finished, its final
    ``checkpoint.pt`` where that is later than the last of them (training writes at most one snapshot per batch,
    so a batch longer than ``--snapshot-minutes`` skips one, and the end of the window has none of its own)."""
    folder = run.folder(runs)
    found = [p for _, p in sorted((float(p.stem[len("checkpoint_"):-len("min")]), p)
                                  for p in folder.glob("checkpoint_*min.pt"))]
    try:
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):
        return found
    if summary.get("interrupted") or "stopped" in summary or not (folder / "checkpoint.pt").exists():
        return found
    if not found or snapshot_counters(found[-1], eval_dir(run, runs))["frames"] < summary["counters"]["frames"]:
        found.append(folder / "checkpoint.pt")
    return found


def eval_dir(run, runs: Path) -> Path:
    return runs / "evals" / run.name


def eval_path(run, runs: Path, snap: Path, eps: float) -> Path:
    """The evaluation JSON of snapshot ``snap`` of ``run`` at ``eps`` (its stem names the run, for the progress)."""
    return eval_dir(run, runs) / f"{run.name}__{snap.stem}_eps{eps:g}.json"


def final_files(run, runs: Path, epsilons) -> list[Path]:
    """The evaluations and counters of ``run``'s final ``checkpoint.pt``: stale once it trains further."""
    final = run.folder(runs) / "checkpoint.pt"
    return [eval_dir(run, runs) / f"{final.stem}_counters.json", *(eval_path(run, runs, final, e) for e in epsilons)]


def snapshot_cases(run, runs: Path, epsilons) -> list:
    from torchrl_hgat.experiments import Case

    return [Case(snap, eps, eval_path(run, runs, snap, eps))
            for snap in snapshots(run, runs) for eps in epsilons]


def snapshot_counters(snap: Path, cache_dir: Path) -> dict:
    """The counters (frames, updates, train_seconds, ...) ``snap`` recorded, cached beside its evaluations."""
    cache = cache_dir / f"{snap.stem}_counters.json"
    try:
        return json.loads(cache.read_text())
    except (OSError, ValueError):
        pass
    from torchrl_hgat.checkpoint import load_checkpoint

    counters = load_checkpoint(snap)["counters"]
    cache.parent.mkdir(parents=True, exist_ok=True)
    cache.write_text(json.dumps(counters))
    return counters


def run_curves(run, runs: Path, epsilons, metric: str) -> dict:
    """``{f"{eps:g}": [[seconds, frames, mean, std], ...]}`` over the run's evaluated snapshots."""
    curves = {f"{eps:g}": [] for eps in epsilons}
    for snap in snapshots(run, runs):
        counters = None
        for eps in epsilons:
            path = eval_path(run, runs, snap, eps)
            try:
                m = json.loads(path.read_text())["metrics"][metric]
            except (OSError, ValueError, KeyError):
                continue
            counters = counters or snapshot_counters(snap, eval_dir(run, runs))
            curves[f"{eps:g}"].append([counters["train_seconds"], counters["frames"], m["mean"], m["std"]])
    return curves


def library() -> dict:
    """The folder of the ``torchrl_hgat`` the runs train with, and its git commit where it is a checkout."""
    import subprocess

    import torchrl_hgat

    root = Path(torchrl_hgat.__file__).resolve().parents[1]
    try:
        commit = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    return {"path": str(root), "commit": commit}


def results(args, settings, configs, groups, runs: Path, command: str, failed: dict, log: list,
            machine_block: dict) -> dict:
    """The result of every group so far (a group whose runs have no evaluation yet is listed without curves)."""
    from benchmarks.common import at_end

    reference = next(iter(settings))
    out_groups = []
    for group, members in groups:
        entries = []
        for run in members:
            summary = None
            try:
                summary = json.loads((run.folder(runs) / "summary.json").read_text())
            except (OSError, ValueError):
                pass
            curves = run_curves(run, runs, args.epsilons, args.metric)
            entries.append({"setting": run.point, "seed": run.seed, "run": run.name, "reference": run.point == reference,
                            "overrides": settings[run.point], "env": configs[run.point].env.name,
                            "counters": summary["counters"] if summary else None,
                            "frames_per_second": summary["throughput"]["frames_per_second"] if summary else None,
                            "curves": curves,
                            "figures": {e: analyse([(s, v) for s, _, v, _ in c], args.targets, args.at_seconds)
                                        for e, c in curves.items()}})
        for entry in entries:
            ref = next(e for e in entries if e["reference"] and e["seed"] == entry["seed"])
            entry["ratios"] = {e: ratios(f, ref["figures"][e]) for e, f in entry["figures"].items()}
            for e, f in entry["figures"].items():
                last = entry["curves"][e][-1][0] if entry["curves"][e] else None
                ref_last = ref["curves"][e][-1][0] if ref["curves"][e] else None
                entry["ratios"][e]["seconds_to_target_bound"] = {
                    k: seconds_ratio_bound(v, ref["figures"][e]["seconds_to_target"][k], last, ref_last)
                    for k, v in f["seconds_to_target"].items()}
        if not any(any(e["curves"].values()) for e in entries):
            continue  # not evaluated yet
        out_groups.append({"group": group, "runs": entries,
                           "window": next((w for w in log if w["group"] == group), None)})
    return {"question": __doc__.split("\n")[0] + " " + __doc__.split("\n")[1].strip(),
            "command": command, "machine": at_end(machine_block), "library": library(),
            "mode": args.mode, "reference": reference, "settings": settings, "sets": args.set,
            "minutes": args.minutes, "snapshot_minutes": args.snapshot_minutes, "seeds": args.seeds,
            "episodes": args.episodes, "epsilons": args.epsilons, "eval_seed": args.eval_seed, "metric": args.metric,
            "targets": args.targets, "at_seconds": args.at_seconds,
            "interpolation": "linear between consecutive snapshots; seconds to a target: the first crossing (the "
                             "first snapshot's seconds if it already meets it, None if never reached); value at t: "
                             "None outside the snapshots' seconds; ratios setting/reference of the same group and "
                             "seed (seconds: < 1 faster; values: > 1 better); seconds_to_target_bound: where only "
                             "one run reaches a target, the bound its ratio keeps (['<', s / the reference's last "
                             "snapshot seconds] or ['>', last snapshot seconds / the reference's s])",
            "curve_columns": ["train_seconds", "frames", "mean", "std"],
            "groups": out_groups, "failed": failed}


def _num(value, digits=3) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def _secs(value) -> str:
    return "not reached" if value is None else f"{value:.0f}"


def _ratio_cell(rat: dict, key: str) -> str:
    bound = rat["seconds_to_target_bound"][key]
    return f"{bound[0]} {bound[1]:.2f}" if bound else _num(rat["seconds_to_target"][key], 2)


def markdown(result: dict) -> str:
    lines = [f"# Time to target: {result['metric']} per training second", "", f"Command: `{result['command']}`", "",
             f"Machine: {result['machine']['cpu']}, {result['machine']['cores']} cores; versions: "
             + ", ".join(f"{k} {result['machine'][k]}" for k in ("torch", "torchrl", "tensordict"))
             + f"; library: {result['library']['path']}"
             + (f" at {result['library']['commit'][:7]}" if result["library"]["commit"] else ""), "",
             f"Each run: {result['minutes']:g} training minutes, one torch thread, a snapshot every "
             f"{result['snapshot_minutes']:g} min, each evaluated on {result['episodes']} episodes (seed "
             f"{result['eval_seed']}). Common overrides: `{' '.join(result['sets']) or '(none)'}`. Interpolation: "
             f"{result['interpolation']}. Ratios in brackets, against `{result['reference']}` of the same group ('< x': the "
             "reference had not reached the target by its last snapshot, so the ratio is below x; '> x': this run "
             "had not).", ""]
    for eps in (f"{e:g}" for e in result["epsilons"]):
        lines += [f"## eps = {eps}", "",
                  "| group | setting | seed | frames | frames/s | "
                  + " | ".join(f"s to {t:g}" for t in result["targets"]) + " | "
                  + " | ".join(f"{result['metric']} at {t:g} s" for t in result["at_seconds"])
                  + f" | last snapshot (s, {result['metric']}) |",
                  "|" + "---|" * (6 + len(result["targets"]) + len(result["at_seconds"]))]
        for group in result["groups"]:
            for run in group["runs"]:
                fig, rat, curve = run["figures"][eps], run["ratios"][eps], run["curves"][eps]
                if not curve:
                    continue
                cells = [f"{_secs(fig['seconds_to_target'][k])}" + ("" if run["reference"] else
                                                                     f" ({_ratio_cell(rat, k)})")
                         for k in fig["seconds_to_target"]]
                cells += [f"{_num(fig['value_at'][k])}" + ("" if run["reference"] else
                                                           f" ({_num(rat['value_at'][k], 2)})")
                          for k in fig["value_at"]]
                c = run["counters"] or {}
                fps = run["frames_per_second"]
                lines.append(f"| {group['group']} | {run['setting']} | {run['seed']} | {c.get('frames', '–')} | "
                             f"{_num(fps, 1)} | " + " | ".join(cells)
                             + f" | {curve[-1][0]:.0f}, {curve[-1][2]:.3f} |")
        lines.append("")
    windows = [g["window"] for g in result["groups"] if g.get("window")]
    if windows:
        lines += ["Load average (1 min) at the start and end of each group's training: "
                  + "; ".join(f"{w['group']} {w['load_start'][0]:.2f} -> {w['load_end'][0]:.2f}" for w in windows), ""]
    if result["failed"]:
        lines += ["Failed: " + "; ".join(f"{k}: {v}" for k, v in result["failed"].items()), ""]
    return "\n".join(lines)


def plot(result: dict, out: Path) -> list[Path]:
    """``time_to_target_<env>.png`` per env: the metric against training seconds, a panel per epsilon."""
    from torchrl_hgat.plots import plot_training

    paths = []
    for env in sorted({r["env"] for g in result["groups"] for r in g["runs"]}):
        histories = {}
        for group in result["groups"]:
            for run in group["runs"]:
                if run["env"] != env or not any(run["curves"].values()):
                    continue
                rows = [{"seconds": s, f"eval/{result['metric']} eps={e}": v}
                        for e, c in run["curves"].items() for s, _, v, _ in c]
                label = run["setting"] + (f" [{group['group']}]" if result["mode"] == "pairs" else "")
                histories[label + (f" seed {run['seed']}" if len(result["seeds"]) > 1 else "")] = \
                    sorted(rows, key=lambda r: r["seconds"])
        if histories:
            keys = [f"eval/{result['metric']} eps={e:g}" for e in result["epsilons"]]
            paths.append(plot_training(histories, out / f"time_to_target_{env}.png", keys=keys, x="seconds"))
    return paths


def write(result: dict, out: Path) -> list[Path]:
    from benchmarks.common import write_json

    write_json(out / "time_to_target.json", result)
    (out / "time_to_target.md").write_text(markdown(result))
    return [out / "time_to_target.json", out / "time_to_target.md", *plot(result, out)]


def print_figures(result: dict, group: str) -> None:
    eps = f"{result['epsilons'][0]:g}"
    for run in (r for g in result["groups"] for r in g["runs"] if g["group"] == group):
        figures = run["figures"][eps]
        print(f"  {run['run']}: eps {eps} seconds to " + ", ".join(
            f"{k}: {_secs(v)}" for k, v in figures["seconds_to_target"].items()) + "; at " + ", ".join(
            f"{k} s: {_num(v)}" for k, v in figures["value_at"].items()), flush=True)


def main(argv=None) -> int:
    from benchmarks.common import command, machine

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    try:
        check_args(args)
        settings, configs, groups = plan(args)
    except ConfigError as err:
        print(f"time_to_target.py: error: {err}", file=sys.stderr)
        return 2
    from torchrl_hgat.experiments import evaluate_cases, train_runs
    from torchrl_hgat.experiments.launch import launch_config, run_state

    cmd = command("time_to_target", [a for a in argv if a != "--report"])
    block = machine()
    runs, out = Path(args.runs), Path(args.out)
    log_path = runs / "windows.json"
    try:
        log = json.loads(log_path.read_text())
    except (OSError, ValueError):
        log = []
    if args.report:
        result = results(args, settings, configs, groups, runs, cmd, {}, log, block)
        for group in result["groups"]:
            print_figures(result, group["group"])
        print(f"wrote {', '.join(str(p) for p in write(result, out))}", flush=True)
        return 0
    runs.mkdir(parents=True, exist_ok=True)
    failed: dict[str, str] = {}
    start = time.time()
    for i, (group, members) in enumerate(groups, 1):
        print(f"[group {i}/{len(groups)}] {group}: {', '.join(r.name for r in members)} "
              f"({time.time() - start:.0f} s elapsed)", flush=True)
        for run in members:  # a run trained anew: evaluations of an earlier run of that name are stale
            if not (run.folder(runs) / "checkpoint.pt").exists():
                shutil.rmtree(eval_dir(run, runs), ignore_errors=True)
        group_configs = {r.point: configs[r.point] for r in members}
        load_start = list(os.getloadavg())
        try:
            pending = [r.name for r in members if run_state(r, launch_config(r, group_configs[r.point], runs),
                                                            runs)[0] != "finished"]
            train_failed = train_runs(members, group_configs, runs, args.workers,
                                      stale=lambda run: final_files(run, runs, args.epsilons))
        except ConfigError as err:
            print(f"time_to_target.py: error: {err}", file=sys.stderr)
            return 2
        failed.update(train_failed)
        if pending:  # the load while this group trained (a rerun that trains nothing keeps the first record)
            log = [w for w in log if w["group"] != group] + [
                {"group": group, "load_start": load_start, "load_end": list(os.getloadavg()), "trained": pending}]
            log_path.write_text(json.dumps(log, indent=2))
        trained = [r for r in members if r.name not in train_failed]
        cases = [c for r in trained for c in snapshot_cases(r, runs, args.epsilons)]
        failed.update(evaluate_cases(cases, args.episodes, args.eval_seed, args.workers, what="snapshot/epsilon"))
        result = results(args, settings, configs, groups[:i], runs, cmd, failed, log, block)
        paths = write(result, out)
        print_figures(result, group)
        print(f"  wrote {', '.join(str(p) for p in paths)}", flush=True)
    print(f"done in {time.time() - start:.0f} s" + (f"; failed: {failed}" if failed else ""), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
