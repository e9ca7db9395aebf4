#!/usr/bin/env bash
# Does communication (C) help where PoIs are clustered? HGAT-VB without C (model.comm=false) in the authors'
# earlier setting (env=uav_recon_drgn), with the recipe of `torchrl-hgat reproduce` (its `overrides`, so the
# runs are comparable with the reproduction's drgn_n20_hgat_vb_s*), 3 seeds, two at a time (one thread each);
# then 100 seeded evaluation episodes of each under epsilon 0.3 and 0, and a table against the full model's
# evaluations in REPRO (the reproduction's folder, or its committed copy).
# Usage: bash benchmarks/drgn_comm_ablation.sh [FRAMES=320000] [OUT=/tmp/drgn_no_c]
#        [REPRO=benchmarks/results/reproduce_320k] [RESULTS=benchmarks/results/drgn_comm_ablation]
set -euo pipefail
frames=${1:-320000}; out=${2:-/tmp/drgn_no_c}; repro=${3:-benchmarks/results/reproduce_320k}
results=${4:-benchmarks/results/drgn_comm_ablation}
export OMP_NUM_THREADS=1
mkdir -p "$results"
recipe() {  # the reproduction's overrides of run drgn_n20_hgat_vb_no_c_s$1
  python -c "from pathlib import Path; from torchrl_hgat.reproduce import Run, overrides
print('\n'.join(overrides(Run('drgn_n20_hgat_vb_no_c_s$1', 'hgat_vb_no_c', 'uav_recon_drgn', 20, $1,
                              ['model.comm=false']), $frames, 'fp32', Path('$out'))))"
}
train() { mapfile -t args < <(recipe "$1"); python -m torchrl_hgat train "${args[@]}" > "$out/train_s$1.log" 2>&1; }
mkdir -p "$out"
train 0 & train 1 & wait
train 2 &
for seed in 0 1 2; do
  [ "$seed" = 2 ] && wait
  for eps in 0.3 0; do
    python -m torchrl_hgat evaluate --checkpoint "$out/runs/drgn_n20_hgat_vb_no_c_s$seed/checkpoint.pt" \
      --episodes 100 --epsilon "$eps" --out "$results/no_c_s${seed}_eps$eps.json"
  done
  mkdir -p "$results/runs/drgn_n20_hgat_vb_no_c_s$seed"
  cp "$out/runs/drgn_n20_hgat_vb_no_c_s$seed/"{history.jsonl,summary.json} "$results/runs/drgn_n20_hgat_vb_no_c_s$seed/"
done
python - "$repro" "$results" "bash $0 $*" <<'PY'
import json, statistics, sys
from pathlib import Path
repro, results, command = Path(sys.argv[1]), Path(sys.argv[2]), sys.argv[3]
rows = {}
for label, pattern in (("HGAT-VB", "evals/drgn_n20_hgat_vb_s{}_at20_eps{}.json"), ("without C", "no_c_s{}_eps{}.json")):
    base = repro if label == "HGAT-VB" else results
    for eps in ("0.3", "0"):
        runs = [json.loads((base / pattern.format(s, eps)).read_text())["metrics"] for s in range(3)]
        rows[f"{label}|{eps}"] = {m: {"mean": statistics.mean(r[m]["mean"] for r in runs),
                                      "std": statistics.pstdev(r[m]["mean"] for r in runs)}
                                  for m in ("coverage", "fairness", "energy")}
lines = ["| model | eps | coverage | fairness | energy |", "|---|---|---|---|---|"]
for key, e in rows.items():
    label, eps = key.split("|")
    lines.append(f"| {label} | {eps} | " + " | ".join(f"{e[m]['mean']:.3f} ± {e[m]['std']:.3f}"
                                                     for m in ("coverage", "fairness", "energy")) + " |")
print("\n".join(lines))
(results / "table.md").write_text("\n".join(lines) + "\n")
(results / "table.json").write_text(json.dumps({"command": command, "table": rows}, indent=2))
PY
