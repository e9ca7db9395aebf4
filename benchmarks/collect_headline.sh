#!/usr/bin/env bash
# Checkpoints, curves and evaluations of benchmarks/headline_runs.sh, written to benchmarks/results/:
#   checkpoints/hgat_vb_uav_n20.pt (the headline), checkpoints/budget33_vb_uav_n{10,20,30,40}.pt (the
#   equal-budget policies; N = 20 is the headline's snapshot at BUDGET minutes), runs/headline_*/ (histories),
#   curves_hgat_vb_uav_n20*, uav_transfer_headline*, uav_transfer_budget33*, uav_placement_bound.json.
# Usage: bash benchmarks/collect_headline.sh [EPISODES=200] [RUN_ROOT=runs/headline] [BUDGET_MINUTES=33]
set -euo pipefail
episodes=${1:-200}
root=${2:-runs/headline}
budget=${3:-33}
res=benchmarks/results
ck=$res/checkpoints
mkdir -p "$ck" "$res/runs"
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2}

cp "$root/vb_uav_n20/checkpoint.pt" "$ck/hgat_vb_uav_n20.pt"
cp "$root/vb_uav_n20/checkpoint_${budget}min.pt" "$ck/budget${budget}_vb_uav_n20.pt"
for n in 10 20 30 40; do
  [ "$n" = 20 ] || cp "$root/vb_uav_n$n/checkpoint.pt" "$ck/budget${budget}_vb_uav_n$n.pt"
  mkdir -p "$res/runs/headline_vb_uav_n$n"
  cp "$root/vb_uav_n$n"/{history.jsonl,summary.json} "$res/runs/headline_vb_uav_n$n/"
done

python benchmarks/plot_training.py --runs "bf16, 3-step"=$root/vb_uav_n20 \
  "fp32, 1-step (session 1)"=$res/runs/hgat_vb_uav_n20_s1 --out "$res/curves_hgat_vb_uav_n20"
python benchmarks/uav_transfer.py --checkpoint "$ck/hgat_vb_uav_n20.pt" --episodes "$episodes" \
  --out "$res/uav_transfer_headline"
python benchmarks/uav_transfer.py --checkpoint "$ck/budget${budget}_vb_uav_n20.pt" --episodes "$episodes" \
  --trained-at 10="$ck/budget${budget}_vb_uav_n10.pt" 30="$ck/budget${budget}_vb_uav_n30.pt" \
  40="$ck/budget${budget}_vb_uav_n40.pt" --out "$res/uav_transfer_budget${budget}"
python benchmarks/uav_placement_bound.py --episodes "$episodes" --threads "$OMP_NUM_THREADS" \
  --out "$res/uav_placement_bound"
