#!/usr/bin/env bash
# HGAT-AC against HGAT-VB at equal frame budgets (issue #9), one CPU thread per run, two runs at once:
#   core 1: HGAT-AC on UAV recon, N = 20, 320,000 frames
#   core 2: HGAT-VB on UAV recon, N = 20, 320,000 frames, then HGAT-AC on predator-prey (both sides learning),
#           755,200 frames (the frames of the committed HGAT-VB predator-prey run, budget10_vb_pp)
# The recipe is budget_runs.sh's (hidden 128, 32 worlds, 32 updates per 3,200 frames, epsilon 0.9 -> 0.3 over
# 200K frames), in fp32; budgets are frames, so the figures do not depend on the machine's load.
# Usage: bash benchmarks/ac_runs.sh [RUN_ROOT=benchmarks/results/runs]
set -euo pipefail
root=${1:-benchmarks/results/runs}
common=(model.hidden=128 model.dtype=fp32 env.num_envs=32 training.threads=1 training.frames_per_batch=3200
        training.updates_per_batch=32 training.warmup_frames=3200 algo.eps_decay_frames=200000
        training.progress=false training.checkpoint_every=10 training.eval_episodes=0)
run() { OMP_NUM_THREADS=1 python -m torchrl_hgat train "${common[@]}" "$@"; }
run algo=hgat_ac training.total_frames=320000 "training.out_dir=$root/frames320k_ac_uav_n20" &
{ run algo=hgat_vb training.total_frames=320000 "training.out_dir=$root/frames320k_vb_uav_n20"
  run algo=hgat_ac env=predator_prey training.total_frames=755200 "training.out_dir=$root/frames755k_ac_pp"; } &
wait
