"""Training frames/s on an idle machine and beside busy processes, per torch thread setting (issue 23).

    python benchmarks/thread_contention.py [--frames 9600] [--busy 2] \
        [--out benchmarks/results/thread_contention/thread_contention.json]

Each case trains the quickstart's recipe (HGAT-VB, UAV recon N = 20, hidden 64, fp32) for ``--frames`` frames in
a fresh process and reads frames/s from its ``summary.json``:
- ``threads=2``: two torch threads whatever the load (the quickstart before issue 23);
- ``threads=2, OMP_WAIT_POLICY=PASSIVE``: the same, with OpenMP's threads sleeping instead of spinning at a barrier;
- ``threads=1``: one thread;
- ``threads=auto``: ``training.threads=0``, the library's choice (one thread per idle core, see
  ``torchrl_hgat.bookkeeping.choose_threads``).
Every case runs idle and beside ``--busy`` processes that spin on a core each (started before the case, ended
after). The ratio ``loaded / idle`` of each case is what the issue's target reads (>= 1/4).
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# HGAT-VB at lr 1e-3, 32 updates per batch and a target copy every 5 updates: the settings of the committed result
FIRST_RECIPE = ("training.lr=1e-3", "training.updates_per_batch=32", "algo.target_update_interval=5")
RECIPE = ["env.num_envs=32", "model.hidden=64", "model.dtype=fp32", "model.frame=absolute", "training.seed=0",
          *FIRST_RECIPE, "training.frames_per_batch=3200", "training.warmup_frames=3200",
          "algo.eps_decay_frames=100000", "training.checkpoint_every=0", "training.eval_episodes=0",
          "training.progress=false", "training.logger=none"]
CASES = {"threads=2": (["training.threads=2"], {}),
         "threads=2, OMP_WAIT_POLICY=PASSIVE": (["training.threads=2"], {"OMP_WAIT_POLICY": "PASSIVE"}),
         "threads=1": (["training.threads=1"], {}),
         "threads=auto": (["training.threads=0"], {})}
SPIN = "while True: pass"


def lscpu_model() -> str:
    try:
        out = subprocess.run(["lscpu"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return platform.processor()
    return next((line.split(":", 1)[1].strip() for line in out.splitlines() if line.startswith("Model name")), "")


def run_case(overrides: list[str], env: dict, frames: int) -> dict:
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, "-m", "torchrl_hgat", "train", *RECIPE, f"training.total_frames={frames}",
               f"training.out_dir={out}", *overrides]
        proc = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **env})
        if proc.returncode:
            raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
        counters = json.loads((Path(out) / "summary.json").read_text())["counters"]
    chosen = [line for line in proc.stderr.splitlines() if "threads" in line]
    return {"frames_per_second": counters["frames"] / counters["train_seconds"],
            "train_seconds": counters["train_seconds"], "threads_line": chosen[-1] if chosen else ""}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=9600, help="training frames per case (multiple of 3200)")
    parser.add_argument("--busy", type=int, default=2, help="spinning processes of the loaded condition")
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES), help="cases to run")
    parser.add_argument("--out", default="benchmarks/results/thread_contention/thread_contention.json")
    args = parser.parse_args()
    results = {}
    for name in args.cases:
        overrides, env = CASES[name]
        results[name] = {"idle": run_case(overrides, env, args.frames)}
        spinners = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(args.busy)]
        try:
            time.sleep(2)
            results[name]["loaded"] = run_case(overrides, env, args.frames)
        finally:
            for p in spinners:
                p.kill()
                p.wait()
        r = results[name]
        r["loaded_over_idle"] = r["loaded"]["frames_per_second"] / r["idle"]["frames_per_second"]
        print(f"{name:<36} idle {r['idle']['frames_per_second']:7.0f} frames/s   beside {args.busy} busy "
              f"{r['loaded']['frames_per_second']:7.0f} frames/s   ratio {r['loaded_over_idle']:.2f}", flush=True)
    import torch

    record = {"command": "python " + " ".join(sys.argv), "frames": args.frames, "busy_processes": args.busy,
              "results": results, "machine": {"lscpu_model": lscpu_model(), "cores": os.cpu_count(),
                                             "load_average_at_end": os.getloadavg()},
              "versions": {"torch": torch.__version__, "python": platform.python_version()}}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(record, indent=2))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
