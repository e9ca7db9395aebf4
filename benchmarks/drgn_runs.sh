#!/usr/bin/env bash
# HGAT-VB in the authors' earlier public setting (env=uav_recon_drgn: clustered PoIs, max speed 4, acc 2) with
# the literal headline's recipe (hidden 128, 3-step returns, epsilon 0.9 -> 0.3 over 200K frames), fp32, two
# seeds at once (one thread each), FRAMES frames or MINUTES minutes each, whichever comes first; then 200
# seeded evaluation episodes of each under epsilon 0.3 and 0.
# Usage: bash benchmarks/drgn_runs.sh [FRAMES=640000] [MINUTES=25] [RUN_ROOT=benchmarks/results/runs]
set -euo pipefail
frames=${1:-640000}; minutes=${2:-25}; root=${3:-benchmarks/results/runs}
recipe=(env=uav_recon_drgn model.hidden=128 model.dtype=fp32 algo.n_steps=3 env.num_envs=32 training.threads=1
        training.frames_per_batch=3200 training.updates_per_batch=32 "training.total_frames=$frames"
        "training.time_limit_minutes=$minutes" training.warmup_frames=3200 algo.eps_decay_frames=200000
        training.progress=false training.checkpoint_every=10 training.eval_episodes=0 training.logger=none)
export OMP_NUM_THREADS=1
for seed in 0 1; do
  python -m torchrl_hgat train "${recipe[@]}" "training.seed=$seed" "training.out_dir=$root/drgn_vb_uav_n20_s$seed" &
done
wait
for seed in 0 1; do
  for eps in 0.3 0; do
    python -m torchrl_hgat evaluate --checkpoint "$root/drgn_vb_uav_n20_s$seed/checkpoint.pt" --episodes 200 \
      --epsilon "$eps" --out "benchmarks/results/drgn_vb_uav_n20_s${seed}_eps$eps.json" &
  done
  wait
done
