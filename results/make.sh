#!/usr/bin/env bash
# Regenerate what results/ holds, with the commands recorded beside each output.
# Usage: bash results/make.sh [paper|k_sweep|rsv_variants|ppo|bench|demo|all]...  (default: all)
# Resumable: an evaluation folder whose per-episode files (episodes/, not committed) exist from
# an interrupted run here continues with --resume; otherwise it starts afresh with --force
# (which removes only the evaluation's own files). PPO models are not re-trained: their
# evaluations are re-run (results/ppo/make.sh evaluate figures). About 15 min on 2 cores.
set -euo pipefail
cd "$(dirname "$0")/.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
stages=("$@")
[[ ${#stages[@]} -gt 0 ]] || stages=(all)
want() { [[ " ${stages[*]} " == *" $1 "* || " ${stages[*]} " == *" all "* ]]; }

# evaluate OUT ARGS...: a fresh run into OUT, or the continuation of an interrupted one
evaluate() {
  local out=$1
  shift
  if [[ -d $out/episodes ]]; then
    rigid-env evaluate --resume --out "$out" --no-progress
  else
    rigid-env evaluate "$@" --workers 2 --no-progress --force --out "$out"
  fi
}

rigid-env warmup # compile the kernels once, before the worker processes start
if want paper; then
  evaluate results/paper --policy fim --policy full_svd=full_svd:solver=exact \
    --policy r=r:solver=exact --policy rs=rs:solver=exact --policy rsv --episodes 250 \
    --timing-episodes 1 --timing-horizon-epochs 40
fi
if want k_sweep; then
  evaluate results/k_sweep --policy K5=rsv:prune_k=5,solver=exact \
    --policy K10=rsv:prune_k=10,solver=exact --policy K20=rsv:prune_k=20,solver=exact \
    --policy K40=rsv:prune_k=40,solver=exact --policy K80=rsv:prune_k=80,solver=exact \
    --episodes 250 --timing-episodes 0
fi
if want rsv_variants; then
  evaluate results/rsv_variants --policy rss=rsv:solver=exact \
    --policy recent=rsv:priority=recent,solver=exact \
    --policy fisher=rsv:priority=fisher,solver=exact \
    --policy unit_rows=rsv:unit_rows=true,solver=exact \
    --policy sparse_edges=rsv:edges=sparse,solver=exact --episodes 250 --timing-episodes 0
fi
if want ppo; then
  # --resume with the recorded configs: every episode whose file is missing (all of them on a
  # fresh clone: episodes/ is not committed) is run again, then the tables are rewritten
  bash results/ppo/make.sh evaluate
  bash results/ppo/make.sh figures
fi
if want bench; then
  rigid-env bench env --out results/bench
  rigid-env bench planners --out results/bench
  rigid-env bench vector --out results/bench
  rigid-env bench train --out results/bench
  # issue 23's speed check: the paper scenario's env and batched-env rates against main before
  # the stages landed (16821be), both trees timed side by side in alternating rounds
  rigid-env bench compare --base 16821be --rounds 15 --out results/bench
fi
if want demo; then
  rigid-env demo --out results/demo --policy rsv --seed 0 > results/demo/summary.txt
fi
