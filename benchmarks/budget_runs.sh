#!/usr/bin/env bash
# Equal-budget training runs (one CPU thread each, BUDGET minutes of training time each):
#   HGAT-VB on UAV recon at N = 10, 20, 30, 40 (fp32), and at N = 20 in bf16;
#   HGAT-AC on UAV recon at N = 20 (fp32); HGAT-VB and HGAT-AC on predator-prey, both sides learning (bf16).
# Usage: bash benchmarks/budget_runs.sh [BUDGET_MINUTES=10] [RUN_ROOT=runs/budget] [NAMES...]
# Each run writes RUN_ROOT/NAME/{history.jsonl,summary.json,checkpoint.pt}.
set -euo pipefail
budget=${1:-10}
root=${2:-runs/budget}
shift $(( $# > 2 ? 2 : $# ))
common=(model.hidden=128 env.num_envs=32 training.threads=1 training.frames_per_batch=3200
        training.updates_per_batch=32 training.total_frames=100000000 "training.time_limit_minutes=$budget"
        training.warmup_frames=3200 algo.eps_decay_frames=200000 training.progress=false training.checkpoint_every=10)
declare -A runs=(
  [vb_uav_n10]="env.n_uavs=10 model.dtype=fp32"
  [vb_uav_n20]="env.n_uavs=20 model.dtype=fp32"
  [vb_uav_n30]="env.n_uavs=30 model.dtype=fp32"
  [vb_uav_n40]="env.n_uavs=40 model.dtype=fp32"
  [vb_uav_n20_bf16]="env.n_uavs=20 model.dtype=bf16"
  [ac_uav_n20]="algo=hgat_ac env.n_uavs=20 model.dtype=fp32"
  [vb_pp]="env=predator_prey model.dtype=bf16"
  [ac_pp]="algo=hgat_ac env=predator_prey model.dtype=bf16"
  # recipe variants against vb_uav_n20_bf16 (run by name: bash benchmarks/budget_runs.sh 10 runs/budget_extra NAME)
  [vb_uav_n20_bf16_double]="env.n_uavs=20 model.dtype=bf16 algo.double_dqn=true"
  [vb_uav_n20_bf16_h256]="env.n_uavs=20 model.dtype=bf16 model.hidden=256"
  [vb_uav_n20_bf16_nstep3]="env.n_uavs=20 model.dtype=bf16 algo.n_steps=3"
  [vb_uav_n20_bf16_nstep5]="env.n_uavs=20 model.dtype=bf16 algo.n_steps=5"
  [vb_uav_n20_bf16_upd64]="env.n_uavs=20 model.dtype=bf16 training.updates_per_batch=64"
)
order=(vb_uav_n10 vb_uav_n30 vb_uav_n40 vb_uav_n20 vb_uav_n20_bf16 ac_uav_n20 vb_pp ac_pp)
[ $# -gt 0 ] && order=("$@")
for name in "${order[@]}"; do
  echo "== $name: ${runs[$name]} (budget $budget min)"
  # shellcheck disable=SC2086
  OMP_NUM_THREADS=1 torchrl-hgat train "${common[@]}" ${runs[$name]} "training.out_dir=$root/$name"
done
