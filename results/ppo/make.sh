#!/usr/bin/env bash
# Reproduce results/ppo: train the PPO runs, evaluate them beside the planners, draw the curves.
# Resumable: a finished run is skipped, an interrupted one continues from its last checkpoint
# (--resume), and the evaluation continues from its per-episode files (--resume).
# Usage: bash results/ppo/make.sh [train|evaluate|figures|all]   (default: all)
# About 40 minutes of training (14 runs, two at a time) and 25 minutes of evaluation on 2 cores.
# Two runs train at a time (one per core); each uses one torch and one BLAS thread.
set -euo pipefail
cd "$(dirname "$0")/../.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
OUT=results/ppo
STEPS=${STEPS:-500000}
stage=${1:-all}

# uniformly drawn targets with the estimator's grid over [-500, 500]^2 m: the default before the
# grid followed the target region (2026-12-18, docs/method.md section 2); these runs predate it and
# keep it, so that this study reproduces as committed (the suite, results/suite, is the search
# task on the current default)
WIDE=(--target-sampling uniform --estimator-region-m [-500,500,-500,500])
# name mode reward seed [scenario options]; central: 8 episodes in one numpy-batched env, shared: 8 PettingZoo copies
RUNS=(
  "central-rigidity-s0 central rigidity 0"
  "shared-rigidity-s0 shared rigidity 0"
  "central-sparse-s0 central sparse 0"
  "shared-sparse-s0 shared sparse 0"
  "central-rigidity-s1 central rigidity 1"
  "central-sparse-s1 central sparse 1"
  "central-rigidity-s2 central rigidity 2"
  "central-sparse-s2 central sparse 2"
  "central-rigidity-uniform-s0 central rigidity 0 ${WIDE[*]}"
  "central-sparse-uniform-s0 central sparse 0 ${WIDE[*]}"
  "central-rigidity-uniform-s1 central rigidity 1 ${WIDE[*]}"
  "central-sparse-uniform-s1 central sparse 1 ${WIDE[*]}"
  "central-rigidity-uniform-s2 central rigidity 2 ${WIDE[*]}"
  "central-sparse-uniform-s2 central sparse 2 ${WIDE[*]}"
)

train_one() {
  local name=$1 mode=$2 reward=$3 seed=$4 dir=$OUT/$1
  shift 4
  if [[ -f $dir/model.zip ]]; then echo "done: $name"; return; fi
  local vec=()
  [[ $mode == central ]] && vec=(--vec batched)
  if [[ -f $dir/config.json ]]; then
    rigid-env train --out "$dir" --resume --timesteps "$STEPS" --no-progress
  else
    rigid-env train --mode "$mode" --reward "$reward" --seed "$seed" --timesteps "$STEPS" \
      "${vec[@]}" --n-envs 8 --n-steps 256 --checkpoint-every 100000 --out "$dir" --no-progress \
      "$@"
  fi > "$dir.log" 2>&1 || { echo "failed: $name (see $dir.log)"; return 1; }
  echo "trained: $name"
}
export -f train_one
export OUT STEPS

if [[ $stage == train || $stage == all ]]; then
  printf '%s\n' "${RUNS[@]}" | xargs -P 2 -L 1 bash -c 'train_one "$@"' _
fi
# evaluate_ablation FOLDER RUN_SUFFIX [scenario options]: the 3 seeds x 2 rewards of the
# central mode (runs central-<reward><suffix>-s<seed>) on the same 250 episodes
evaluate_ablation() {
  local folder=$1 suffix=$2 abl=()
  shift 2
  for r in rigidity sparse; do for s in 0 1 2; do
    abl+=(--policy "$r-s$s=ppo:$OUT/central-$r$suffix-s$s/model.zip")
  done; done
  rigid-env evaluate --episodes 250 --workers 2 --resume --out "$OUT/$folder" --no-progress \
    --timing-episodes 0 "$@" "${abl[@]}"
}

if [[ $stage == evaluate || $stage == all ]]; then
  rigid-env evaluate --episodes 250 --workers 2 --resume --out $OUT/eval --no-progress \
    --policy ppo-central-rigidity=ppo:$OUT/central-rigidity-s0/model.zip \
    --policy ppo-shared-rigidity=ppo:$OUT/shared-rigidity-s0/model.zip \
    --policy ppo-central-sparse=ppo:$OUT/central-sparse-s0/model.zip \
    --policy ppo-shared-sparse=ppo:$OUT/shared-sparse-s0/model.zip \
    --policy rsv --policy fim --policy random
  # ablation: every seed of the central mode, rigidity-shaped against sparse, on the same episodes
  evaluate_ablation eval-ablation ""
  # generalisation: targets drawn uniformly in the 500 m square (the fixed-target models have
  # only ever seen the target at the origin)
  rigid-env evaluate --episodes 250 --workers 2 --resume --out $OUT/eval-uniform --no-progress \
    "${WIDE[@]}" \
    --policy ppo-central-rigidity-uniform=ppo:$OUT/central-rigidity-uniform-s0/model.zip \
    --policy ppo-central-rigidity=ppo:$OUT/central-rigidity-s0/model.zip \
    --policy rsv --policy fim --policy random
  # ablation on uniformly drawn targets, where the sparse problem is harder
  evaluate_ablation eval-uniform-ablation "-uniform" "${WIDE[@]}"
fi
if [[ $stage == figures || $stage == all ]]; then
  rigid-env curves --out $OUT/curves.png --json $OUT/curves.json \
    --run central-rigidity=$OUT/central-rigidity-s{0,1,2} \
    --run central-sparse=$OUT/central-sparse-s{0,1,2} \
    --run shared-rigidity=$OUT/shared-rigidity-s0 \
    --run shared-sparse=$OUT/shared-sparse-s0
  rigid-env curves --out $OUT/curves-uniform.png --json $OUT/curves-uniform.json \
    --run central-rigidity-uniform=$OUT/central-rigidity-uniform-s{0,1,2} \
    --run central-sparse-uniform=$OUT/central-sparse-uniform-s{0,1,2} \
    --run central-rigidity-fixed=$OUT/central-rigidity-s0
fi
