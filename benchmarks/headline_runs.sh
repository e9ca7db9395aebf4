#!/usr/bin/env bash
# The headline HGAT-VB run on UAV recon and the equal-budget policies trained at other team sizes, side by
# side on the two cores of the machine (one torch thread each):
#   core 1: N = 20 for HEADLINE minutes of training, keeping a checkpoint every BUDGET minutes;
#   core 2: N = 10, 30, 40 one after the other, BUDGET minutes each.
# The N = 20 snapshot at BUDGET minutes (checkpoint_<BUDGET>min.pt) is the transferred policy of the
# equal-budget comparison; the final N = 20 checkpoint is the headline.
# Usage: bash benchmarks/headline_runs.sh [HEADLINE_MINUTES=100] [BUDGET_MINUTES=33] [RUN_ROOT=runs/headline]
set -euo pipefail
headline=${1:-100}
budget=${2:-33}
root=${3:-runs/headline}
recipe=(model.hidden=128 model.dtype=bf16 algo.n_steps=3 env.num_envs=32 training.threads=1
        training.frames_per_batch=3200 training.updates_per_batch=32 training.total_frames=100000000
        training.warmup_frames=3200 algo.eps_decay_frames=200000 training.progress=false
        training.checkpoint_every=10 "training.snapshot_minutes=$budget")
export OMP_NUM_THREADS=1
mkdir -p "$root"
torchrl-hgat train "${recipe[@]}" env.n_uavs=20 "training.time_limit_minutes=$headline" \
  "training.out_dir=$root/vb_uav_n20" > "$root/vb_uav_n20.log" 2>&1 &
headline_pid=$!
for n in 10 30 40; do
  torchrl-hgat train "${recipe[@]}" "env.n_uavs=$n" "training.time_limit_minutes=$budget" \
    "training.out_dir=$root/vb_uav_n$n" > "$root/vb_uav_n$n.log" 2>&1
done
wait "$headline_pid"
