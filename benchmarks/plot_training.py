"""Training curves of one or more runs: episode return, coverage, fairness, energy vs frames and wall-clock.

    python -m benchmarks.plot_training --runs fp32=runs/a bf16=runs/b --out benchmarks/results/BENCHMARK/curves

Reads each run's ``history.jsonl`` (written by ``torchrl-hgat train``) and writes ``OUT_frames.png``,
``OUT_seconds.png`` and ``OUT.json`` (per run: last frames, wall-clock, frames/s and the mean of each episode
statistic over the last ``--tail`` batches).
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from benchmarks.common import write_json
from torchrl_hgat.plots import plot_training, read_history


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", nargs="+", required=True, help="LABEL=RUN_DIR")
    parser.add_argument("--out", required=True)
    parser.add_argument("--tail", type=int, default=10, help="batches averaged for the summary")
    args = parser.parse_args()
    histories = {label: read_history(Path(path) / "history.jsonl")
                 for label, path in (item.split("=", 1) for item in args.runs)}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for x in ("frames", "seconds"):
        plot_training(histories, out.parent / f"{out.name}_{x}.png", x=x)
    summary = {}
    for label, rows in histories.items():
        tail = [r for r in rows[-args.tail:]]
        keys = sorted({k for r in tail for k in r if k.startswith("episode/") and k != "episode/count"})
        summary[label] = {"frames": rows[-1]["frames"], "seconds": rows[-1]["seconds"],
                          "updates": rows[-1]["updates"], "frames_per_second": rows[-1]["frames_per_second"],
                          **{k: sum(r[k] for r in tail if k in r) / max(1, sum(k in r for r in tail)) for k in keys}}
    write_json(out.with_suffix(".json"), summary)
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
