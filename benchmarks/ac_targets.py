"""HGAT-AC against issue #9's targets, from the committed results of ``collect_ac.sh`` (at 2c17c9b; docs/experiments.md).

    python benchmarks/ac_targets.py --out benchmarks/results/ac_targets/ac_targets

Reads the equal-frame UAV runs' evaluation (``results/ac_uav/uav_transfer_ac_vs_vb.json``), the refreshed
tournament (``results/tournament/tournament.json``) and the training histories of the HGAT-AC runs
(``results/ac_uav/runs/``, ``results/tournament/runs/``); writes ``OUT.json`` (every target:
value, threshold, met) and ``OUT_entropy.png`` (the actor's entropy per group against frames), and prints
the table.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path

from torchrl_hgat.plots import plot_training, read_history

RESULTS = Path(__file__).resolve().parent / "results"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default=str(RESULTS / "ac_targets" / "ac_targets"))
    parser.add_argument("--uav-runs", nargs=2, default=["frames320k_ac_uav_n20", "frames320k_vb_uav_n20"])
    parser.add_argument("--pp-run", default="frames755k_ac_pp")
    args = parser.parse_args()
    transfer = json.loads((RESULTS / "ac_uav" / "uav_transfer_ac_vs_vb.json").read_text())["results"]
    scores = json.loads((RESULTS / "tournament" / "tournament.json").read_text())["scores"]
    targets = []
    for eps in ("0.3", "0"):
        ac, vb = (transfer[f"{m} (eps={eps})"]["20"]["coverage"]["mean"] for m in ("HGAT-AC", "HGAT-VB"))
        targets.append({"target": f"UAV N=20 coverage, HGAT-AC / HGAT-VB at equal frames, eps={eps}",
                        "value": ac / vb, "threshold": ">= 0.9", "met": ac / vb >= 0.9, "ac": ac, "vb": vb})
    for prey in scores["ac"]:
        ac, rnd = scores["ac"][prey]["mean"], scores["random"][prey]["mean"]
        targets.append({"target": f"predator-prey score, HGAT-AC predators vs random predators, against {prey} prey",
                        "value": ac, "threshold": f"> {rnd:.3f} (random predators)", "met": ac > rnd})
    s = scores["ac"]["ac"]["mean"]
    targets.append({"target": "predator-prey score, HGAT-AC vs HGAT-AC", "value": s, "threshold": "in [0.2, 0.6]",
                    "met": 0.2 <= s <= 0.6})
    histories = {"UAV recon": read_history(RESULTS / "ac_uav" / "runs" / args.uav_runs[0] / "history.jsonl"),
                 "predator-prey": read_history(RESULTS / "tournament" / "runs" / args.pp_run / "history.jsonl")}
    keys = sorted({k for rows in histories.values() for r in rows for k in r
                   if k.endswith("_entropy") and "_loss_" not in k})
    for key in keys:
        for name, rows in histories.items():
            values = [r[key] for r in rows if key in r]
            if values:
                low = min(values)
                targets.append({"target": f"{name}: minimum of {key} over training (nats)", "value": low,
                                "threshold": "> 0.1", "met": low > 0.1})
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps({"targets": targets}, indent=2))
    plot_training(histories, out.parent / f"{out.name}_entropy.png", keys=keys)
    for t in targets:
        print(f"{'met   ' if t['met'] else 'MISSED'} {t['value']:.3f} ({t['threshold']})  {t['target']}")


if __name__ == "__main__":
    main()
