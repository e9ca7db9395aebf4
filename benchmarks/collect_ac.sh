#!/usr/bin/env bash
# Collect the runs of ac_runs.sh: policies exported to results/checkpoints/, the runs' own checkpoints
# removed (history.jsonl and summary.json stay), curves, the equal-frame UAV evaluation (N = 10-40, seeded,
# eps 0.3 and 0), the refreshed predator-prey tournament and the targets of issue #9.
# Usage: bash benchmarks/collect_ac.sh [EPISODES=200]
set -euo pipefail
episodes=${1:-200}
res=benchmarks/results
ck=$res/checkpoints
export OMP_NUM_THREADS=1
for run in frames320k_ac_uav_n20 frames320k_vb_uav_n20 frames755k_ac_pp; do
  python -m torchrl_hgat export "$res/runs/$run/checkpoint.pt" "$ck/$run.pt"
  rm -rf "$res/runs/$run"/checkpoint*.pt "$res/runs/$run/logs"
done
python benchmarks/plot_training.py --runs HGAT-VB="$res/runs/frames320k_vb_uav_n20" \
  HGAT-AC="$res/runs/frames320k_ac_uav_n20" --out "$res/curves_ac_vs_vb_frames320k"
python benchmarks/uav_transfer.py --checkpoint HGAT-AC="$ck/frames320k_ac_uav_n20.pt" \
  HGAT-VB="$ck/frames320k_vb_uav_n20.pt" --episodes "$episodes" --out "$res/uav_transfer_ac_vs_vb"
sides=(vb="$ck/budget10_vb_pp.pt" ac="$ck/frames755k_ac_pp.pt" heuristic random)
python -m torchrl_hgat tournament --predators "${sides[@]}" --prey "${sides[@]}" --episodes "$episodes" \
  --out "$res/tournament.json"
python benchmarks/ac_targets.py
