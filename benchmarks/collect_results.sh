#!/usr/bin/env bash
# Evaluations, curves and the tournament of the session-1 runs, written to benchmarks/results/ (the newer
# headline and its equal-budget runs are collected by collect_headline.sh).
# Inputs: the session-1 headline run (runs/hgat_vb_uav_n20, see benchmarks/README.md for its command) and the
# equal-budget suite of benchmarks/budget_runs.sh (runs/budget/*).
# Usage: bash benchmarks/collect_results.sh [EPISODES=200]
set -euo pipefail
episodes=${1:-200}
res=benchmarks/results
ck=$res/checkpoints
mkdir -p "$ck" "$res/runs"
export OMP_NUM_THREADS=1

cp runs/hgat_vb_uav_n20/checkpoint.pt "$ck/hgat_vb_uav_n20_s1.pt"
mkdir -p "$res/runs/hgat_vb_uav_n20_s1"
cp runs/hgat_vb_uav_n20/{history.jsonl,summary.json} "$res/runs/hgat_vb_uav_n20_s1/"
for run in runs/budget/*/; do
  name=$(basename "$run")
  cp "$run/checkpoint.pt" "$ck/budget10_$name.pt"
  mkdir -p "$res/runs/budget10_$name"
  cp "$run"/{history.jsonl,summary.json} "$res/runs/budget10_$name/"
done

python benchmarks/plot_training.py --runs "HGAT-VB (N 20)"=runs/hgat_vb_uav_n20 --out "$res/curves_hgat_vb_uav_n20_s1"
python benchmarks/plot_training.py --runs fp32=runs/budget/vb_uav_n20 bf16=runs/budget/vb_uav_n20_bf16 \
  --out "$res/curves_fp32_vs_bf16"
python benchmarks/plot_training.py --runs HGAT-VB=runs/budget/vb_uav_n20 HGAT-AC=runs/budget/ac_uav_n20 \
  --out "$res/curves_vb_vs_ac"

python benchmarks/uav_transfer.py --checkpoint "$ck/hgat_vb_uav_n20_s1.pt" --episodes "$episodes" \
  --out "$res/uav_transfer_headline_s1"
python benchmarks/uav_transfer.py --checkpoint "$ck/budget10_vb_uav_n20.pt" --episodes "$episodes" \
  --trained-at 10="$ck/budget10_vb_uav_n10.pt" 30="$ck/budget10_vb_uav_n30.pt" 40="$ck/budget10_vb_uav_n40.pt" \
  --out "$res/uav_transfer_budget10"
python benchmarks/uav_transfer.py --checkpoint "$ck/budget10_ac_uav_n20.pt" --episodes "$episodes" \
  --out "$res/uav_transfer_ac_budget10"

sides=(vb="$ck/budget10_vb_pp.pt" ac="$ck/budget10_ac_pp.pt" heuristic random)
torchrl-hgat tournament --predators "${sides[@]}" --prey "${sides[@]}" --episodes "$episodes" --out "$res/tournament.json"
