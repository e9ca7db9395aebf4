"""Training frames/s of every registered algorithm at the reproduction's recipe, against a base commit.

    python -m benchmarks.training_throughput [--base c8a36e9] [--frames 16000] [--dtypes fp32 auto] \
        [--algos hgat_vb hgat_ac dqn] [--out benchmarks/results/training_throughput]

Each case trains UAV recon at N = 20 with ``torchrl_hgat.reproduce.overrides`` (hidden 128, 32 worlds,
3,200 frames and 32 updates per batch, one torch thread) for ``--frames`` frames in a fresh process, once with
this tree and once with ``--base`` checked out in a temporary git worktree, the two alternating so that a change
in the machine's load hits both. frames/s counts the batches that update (the first, warm-up batch is left
out), from the history's cumulative ``seconds``; the breakdown (collection: policy, env, the rest; update:
sampling, forward, backward, optimiser) comes from this tree's timers (``time/*`` of each history row).
Writes ``training_throughput.json`` and ``training_throughput.png`` (frames/s per algorithm, both trees, with
the breakdown) to ``--out``, with the command and the machine block (:func:`benchmarks.common.machine`).
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

from benchmarks.common import ROOT, at_end, command, machine, write_json

TIMERS = ("collect_policy", "collect_env", "collect_other", "store", "update_snapshot", "update_sample", "update_forward",
          "update_backward", "update_optim")

# Imports the package of the tree at argv[1] (its `envs/` folder is the package `torchrl_hgat.envs`, as
# pyproject maps it) and trains with the overrides in argv[2:], less those whose key that tree does not know (an
# option added since, e.g. model.frame=absolute, which an older tree has as its only behaviour); their keys go to
# dropped.json in the working directory.
RUNNER = r"""
import importlib.util, sys
root = sys.argv[1]
def load(name, folder):
    spec = importlib.util.spec_from_file_location(name, folder + "/__init__.py", submodule_search_locations=[folder])
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module
load("torchrl_hgat", root + "/torchrl_hgat")
load("torchrl_hgat.envs", root + "/envs")
import json
from torchrl_hgat.config import ConfigError, parse_overrides
from torchrl_hgat.train import train
kept, dropped = [], []
for item in sys.argv[2:]:
    try:
        parse_overrides([*kept, item])
        kept.append(item)
    except ConfigError as err:
        if "unknown config key" not in str(err):
            raise
        dropped.append(item.split("=", 1)[0])
json.dump(dropped, open("dropped.json", "w"))
train(parse_overrides(kept))
"""


def run_case(tree: Path, algo: str, dtype: str, frames: int) -> dict:
    from torchrl_hgat.reproduce import recipe

    with tempfile.TemporaryDirectory() as out:
        from dataclasses import fields

        from torchrl_hgat.algorithms import ALGORITHMS

        argv = [*recipe(algo, "uav_recon", 20, 0, frames, dtype, extra=["training.checkpoint_every=0"]),
                f"training.out_dir={Path(out) / 'runs' / 'bench'}"]
        known = {f.name for f in fields(ALGORITHMS[algo].config_class)}  # PPO has no epsilon schedule
        argv = [o for o in argv if not o.startswith("algo.") or o.split("=", 1)[0][5:] in known]
        env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONPATH": ""}
        proc = subprocess.run([sys.executable, "-c", RUNNER, str(tree), *argv], capture_output=True, text=True,
                              env=env, cwd=out)
        if proc.returncode:
            return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else "failed"}
        rows = [json.loads(line) for line in (Path(out) / "runs" / "bench" / "history.jsonl").read_text().splitlines()]
        dropped = json.loads((Path(out) / "dropped.json").read_text())
    updating = [(a, b) for a, b in zip(rows, rows[1:]) if b["updates"] > a["updates"]]
    seconds = sum(b["seconds"] - a["seconds"] for a, b in updating)
    result = {"frames_per_second": sum(b["frames"] - a["frames"] for a, b in updating) / seconds,
              "updates_per_second": sum(b["updates"] - a["updates"] for a, b in updating) / seconds,
              "batches": len(updating), "dropped_overrides": dropped}
    if "time/batch" in rows[-1]:
        per_batch = {k: sum(b.get(f"time/{k}", 0.0) for _, b in updating) / len(updating) for k in (*TIMERS, "batch")}
        result["seconds_per_batch"] = per_batch
    return result


def plot(record: dict, out: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    cases = [(a, d) for a, by in record["results"].items() for d in by if "error" not in by[d]["this"]]
    fig = Figure(figsize=(max(5.0, 1.2 + 1.1 * len(cases)), 6.4))
    FigureCanvasAgg(fig)
    top, bottom = fig.subplots(2, 1)
    labels = [f"{a}\n{d}" for a, d in cases]
    xs = range(len(cases))
    for shift, tree in ((-0.2, "base"), (0.2, "this")):
        top.bar([x + shift for x in xs], [record["results"][a][d][tree].get("frames_per_second", 0) for a, d in cases],
                0.4, label=f"{tree} ({record[tree + '_commit'][:7]})")
    top.set_xticks(list(xs), labels, fontsize=7)
    top.set_ylabel("frames/s (1 thread)")
    top.legend(fontsize=8)
    top.grid(alpha=0.3, axis="y")
    base = [0.0] * len(cases)
    for key in TIMERS:
        vals = [record["results"][a][d]["this"].get("seconds_per_batch", {}).get(key, 0.0) for a, d in cases]
        bottom.bar(list(xs), vals, 0.6, bottom=base, label=key)
        base = [b + v for b, v in zip(base, vals)]
    bottom.set_xticks(list(xs), labels, fontsize=7)
    bottom.set_ylabel("seconds per batch (this tree)")
    bottom.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(out, dpi=110)


def main() -> None:
    from torchrl_hgat.algorithms import ALGORITHMS

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--base", default="c8a36e9", help="the commit to compare against (a git worktree of it)")
    parser.add_argument("--frames", type=int, default=16000, help="frames per case, the warm-up batch included")
    parser.add_argument("--algos", nargs="+", default=sorted(ALGORITHMS), help="registered algorithms to measure")
    parser.add_argument("--dtypes", nargs="+", default=["fp32", "auto"], choices=("fp32", "auto", "bf16"))
    parser.add_argument("--out", default="benchmarks/results/training_throughput")
    args = parser.parse_args()
    bad = [a for a in args.algos if a not in ALGORITHMS]
    if bad:
        parser.error(f"--algos takes registered algorithms {sorted(ALGORITHMS)}, got {bad}")
    out = Path(args.out)
    block = machine()
    base_commit = subprocess.run(["git", "rev-parse", args.base], cwd=ROOT, capture_output=True, text=True,
                                 check=True).stdout.strip()
    this_commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True,
                                 check=True).stdout.strip()
    dirty = bool(subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                                capture_output=True, text=True).stdout.strip())
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        worktree = Path(tmp) / "base"
        subprocess.run(["git", "worktree", "add", "--detach", str(worktree), base_commit], cwd=ROOT, check=True,
                       capture_output=True)
        try:
            for algo in args.algos:
                for dtype in args.dtypes:
                    if dtype != "fp32" and not ALGORITHMS[algo].bf16:
                        continue  # auto is fp32 for the fp32-only algorithms: the same case again
                    case = {"base": run_case(worktree, algo, dtype, args.frames),
                            "this": run_case(ROOT, algo, dtype, args.frames)}
                    if "error" not in case["base"] and "error" not in case["this"]:
                        case["speedup"] = case["this"]["frames_per_second"] / case["base"]["frames_per_second"]
                    results.setdefault(algo, {})[dtype] = case
                    print(f"{algo:<10} {dtype:<5} base {case['base'].get('frames_per_second', float('nan')):7.0f}  "
                          f"this {case['this'].get('frames_per_second', float('nan')):7.0f} frames/s  "
                          f"x{case.get('speedup', float('nan')):.2f}", flush=True)
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=ROOT, capture_output=True)
    record = {"command": command("training_throughput", sys.argv[1:]), "base_commit": base_commit, "this_commit": this_commit,
              "this_tree_has_uncommitted_changes": dirty, "frames": args.frames, "results": results,
              "machine": at_end(block)}
    write_json(out / "training_throughput.json", record)
    plot(record, out / "training_throughput.png")
    print(f"wrote {out / 'training_throughput.json'} and training_throughput.png")


if __name__ == "__main__":
    main()
