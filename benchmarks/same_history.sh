#!/usr/bin/env bash
# Do two commits train the same? Runs the same seeded short trainings (HGAT-VB on UAV recon, on predator-prey
# with 3-step returns and against fixed flee-nearest prey; DQN and HGAT-AC on UAV recon) with the library of each commit and compares their
# history.jsonl row by row in the columns both commits write (a column one of them adds, e.g. a new metric, is
# listed, not compared), timing columns (seconds, frames_per_second, time/*) left out; and the end-of-training
# evaluation of the HGAT-VB UAV run (4 episodes at the default evaluation seed) in summary.json.
# Usage: bash benchmarks/same_history.sh OLD_COMMIT [NEW_COMMIT=HEAD]    (run from the repository root)
# Both commits need model.frame; the runs pin every setting whose default changed over time (the absolute frame,
# HGAT-VB's lr 1e-3 and target copy every 5 updates, 4 updates per batch), so older commits compare too.
set -euo pipefail
old=$1; new=${2:-HEAD}
work=$(mktemp -d)
common=(model.hidden=32 model.dtype=fp32 model.frame=absolute training.threads=1 training.frames_per_batch=320 training.total_frames=1920
        training.updates_per_batch=4 training.batch_size=32 training.warmup_frames=320 training.progress=false
        training.checkpoint_every=0 training.logger=none)
quiet=(training.eval_episodes=0)  # every run but the HGAT-VB UAV one, which evaluates (a key is given once)
vb=(training.lr=1e-3 algo.target_update_interval=5)
for rev in "$old" "$new"; do
  mkdir -p "$work/$rev/src" && git archive "$rev" | tar -x -C "$work/$rev/src"
  mv "$work/$rev/src/envs" "$work/$rev/src/torchrl_hgat/envs"  # the layout pyproject's package-dir installs
  (cd "$work/$rev/src" &&
   python -m torchrl_hgat train env.num_envs=16 env.n_uavs=4 env.n_pois=12 env.area_size=80 env.episode_length=20 \
     "${common[@]}" "${vb[@]}" training.eval_episodes=4 "training.out_dir=$work/$rev/vb_uav" > /dev/null &&
   python -m torchrl_hgat train env=predator_prey env.num_envs=16 env.episode_length=20 algo.n_steps=3 \
     "${common[@]}" "${quiet[@]}" "${vb[@]}" "training.out_dir=$work/$rev/vb_pp" > /dev/null &&
   python -m torchrl_hgat train env=predator_prey env.num_envs=16 env.episode_length=20 \
     training.fixed_groups=prey=flee_nearest_predator "${common[@]}" "${quiet[@]}" "${vb[@]}" \
     "training.out_dir=$work/$rev/vb_pp_vs_flee" > /dev/null &&
   for algo in dqn hgat_ac; do
     python -m torchrl_hgat train algo=$algo env.num_envs=16 env.n_uavs=4 env.n_pois=12 env.area_size=80 \
       env.episode_length=20 "${common[@]}" "${quiet[@]}" "training.out_dir=$work/$rev/${algo}_uav" > /dev/null
   done)
done
python - "$work/$old" "$work/$new" <<'PY'
import json, sys
same = True
for run in ("vb_uav", "vb_pp", "vb_pp_vs_flee", "dqn_uav", "hgat_ac_uav"):
    rows = [[json.loads(line) for line in open(f"{d}/{run}/history.jsonl")] for d in sys.argv[1:]]
    strip = lambda r: {k: v for k, v in r.items()
                       if k not in ("seconds", "frames_per_second") and not k.startswith("time/")}
    keys = [set(strip(r[0])) if r else set() for r in rows]
    common = lambda r: {k: v for k, v in strip(r).items() if k in keys[0] & keys[1]}
    equal = len(rows[0]) == len(rows[1]) and all(common(a) == common(b) for a, b in zip(*rows))
    same &= equal
    added = ", ".join(sorted(keys[1] - keys[0])) or "none"
    removed = ", ".join(sorted(keys[0] - keys[1])) or "none"
    print(f"{run}: {len(rows[0])} rows, {'identical' if equal else 'DIFFERENT'} in the columns both have "
          f"(columns added: {added}; removed: {removed})")
evals = [json.load(open(f"{d}/vb_uav/summary.json"))["evaluation"] for d in sys.argv[1:]]
equal = evals[0] == evals[1]
same &= equal
print(f"vb_uav evaluation (seed {evals[1]['seed']}, {evals[1]['episodes']} episodes): "
      f"{'identical' if equal else 'DIFFERENT'}")
sys.exit(0 if same else 1)
PY
