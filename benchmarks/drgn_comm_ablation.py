"""Does communication (C) help where PoIs are clustered? HGAT-VB without C in the named setting.

    python benchmarks/drgn_comm_ablation.py --frames 320000 --seeds 3 --episodes 100 --out runs/drgn_no_c \
        --repro benchmarks/results/reproduce_320k --results benchmarks/results/drgn_comm_ablation

Trains HGAT-VB with ``model.comm=false`` in ``env=uav_recon_drgn`` through ``torchrl-hgat reproduce``'s own
machinery (its recipe, ``--workers`` runs at a time with one thread each, resumable in ``--out``), evaluates each
run under epsilon 0.3 and 0, and holds it against the full model's runs ``drgn_n20_hgat_vb_s*`` of the
reproduction in ``--repro`` (its folder or its committed copy, which hold their evaluations). Writes
``RESULTS/table.md`` and ``RESULTS/table.json`` (mean ± std over seeds), the evaluations and every run's
``history.jsonl`` and ``summary.json``.
"""
from __future__ import annotations

import argparse
import json
import shlex
import shutil
import sys
from pathlib import Path

from torchrl_hgat.bookkeeping import versions
from torchrl_hgat.reproduce import (METRICS, aggregate, eval_cases, mean_std_cell, method_run, run_evaluations,
                                    train_runs)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--frames", type=int, default=320_000, help="frames per run (the reproduction's budget)")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..S-1, as the reproduction's full-model runs")
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes per run and epsilon")
    p.add_argument("--workers", type=int, default=2, help="runs (and evaluations) at once, one thread each")
    p.add_argument("--out", default="runs/drgn_no_c", help="folder of the runs and their checkpoints (reused)")
    p.add_argument("--repro", default="benchmarks/results/reproduce_320k", help="the reproduction's folder")
    p.add_argument("--results", default="benchmarks/results/drgn_comm_ablation", help="where the results go")
    args = p.parse_args()
    out, repro, results = Path(args.out), Path(args.repro), Path(args.results)

    full = [method_run("hgat_vb", "uav_recon_drgn", 20, s, args.frames) for s in range(args.seeds)]
    no_c = [method_run("hgat_vb_no_c", "uav_recon_drgn", 20, s, args.frames) for s in range(args.seeds)]
    train_runs(no_c, out, args.workers)
    run_evaluations(no_c, args.episodes, out, args.workers)
    table = {**aggregate(full, repro), **aggregate(no_c, out)}

    lines = [f"| `env=uav_recon_drgn`, N = 20, {args.frames // 1000}K frames | eps | coverage | fairness | energy |",
             "|---|---|---|---|---|"]
    for eps in ("0.3", "0"):
        for label, method in (("HGAT-VB", "hgat_vb"), ("without C", "hgat_vb_no_c")):
            e = table[f"{method}|uav_recon_drgn|20|20|{eps}"]
            lines.append(f"| {label} | {eps} | " + " | ".join(mean_std_cell(e, m) for m in METRICS) + " |")
    print("\n".join(lines))

    (results / "evals").mkdir(parents=True, exist_ok=True)
    for run in no_c:
        for case in eval_cases(run, out):
            shutil.copy(case.path, results / "evals" / case.path.name)
        (results / "runs" / run.name).mkdir(parents=True, exist_ok=True)
        for name in ("history.jsonl", "summary.json"):
            shutil.copy(out / "runs" / run.name / name, results / "runs" / run.name / name)
    (results / "table.md").write_text("\n".join(lines) + "\n")
    command = shlex.join(["python", *sys.argv])
    (results / "table.json").write_text(json.dumps({"command": command, "frames": args.frames, "seeds": args.seeds,
                                                    "episodes": args.episodes, "table": table,
                                                    "versions": versions()}, indent=2))
    print(f"wrote {results / 'table.md'}, {results / 'table.json'}")


if __name__ == "__main__":
    main()
