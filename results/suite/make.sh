#!/usr/bin/env bash
# Reproduce results/suite: train the suite's PPO models, pick each scenario's learned entry on
# validation episodes (rigid-env select), then evaluate every reference policy and the models on
# every scenario and write the leaderboard (rigid-env suite).
# Usage: bash results/suite/make.sh [train|select|evaluate|accuracy|ablation|heldout|design|curves|readme|all] (default: all)
# Episode sets (base seeds, rigid_env/evaluation/config.py): the leaderboard's 0
# (LEADERBOARD_BASE_SEED), the held-out check's 1 (HELDOUT_BASE_SEED), the selection's
# validation episodes 2 (VALIDATION_BASE_SEED); their episode seeds are disjoint
# (tests/test_selection.py).
# Resumable: a finished run is skipped, an interrupted one continues from its last checkpoint;
# the suite continues from its per-episode files (--resume).
# Budget: STEPS (default 1,000,000) env steps per run on the search task, half of it on the
# other scenarios (the "-3m" run: 3,000,000); JOBS (default 2) runs train at a time, one per
# core, each with one kernel, torch and BLAS thread. Training episodes run the whole horizon
# (--terminate-on-success false): the reward then pays w_success for every epoch with the estimate
# within 50 m, which is what T80 and the success-rate curve measure; ending at the first success
# (the env's training default) rewards the first hit only. The two "-term" runs (seed 0, 500,000
# steps) keep that default as the comparison.
set -euo pipefail
cd "$(dirname "$0")/../.."
export OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 NUMBA_NUM_THREADS=1
OUT=results/suite
MODELS=$OUT/models
SELECTION=$OUT/selection
STEPS=${STEPS:-1000000}
stage=${1:-all}
# each run's scenario is a registered one (--scenario, rigid_env.SCENARIOS): its config, and the
# estimator's grid over its target region (the default for a uniform target, docs/method.md
# section 2); the runs below were trained with the same configs spelt out field by field
SEARCH=rigid_env/RSSSearch-v0
# the "-3m" run (one seed, in the ablation): FIM shaping with a wider network and three times
# the steps
LONG=(--net-arch [128,128] --steps 3000000)
# the observation ablation (ablation/models/, not on the leaderboard: the suite evaluates only
# --models): the same FIM shaping and budget as central-fim-s*, the observation followed by the
# 10 x 10 likelihood image of the estimator's grid (--observation likelihood).
ABLATION=$OUT/ablation
LIKELIHOOD=(--observation likelihood)
CNN=(--observation likelihood --features cnn)
JOBS=${JOBS:-2} # runs training at a time
# folder (under results/suite)/name scenario mode reward seed [options], the leaderboard's runs
# first:
# the search task's reward ablation (3 seeds each; "error": the privileged error potential,
# docs/method.md section 6) and one sparse-reward model per other scenario of the first five
# (500,000 steps each); then the ablation's: the PPO tuning ablation (discount 0.995, no entropy
# bonus, 5x the error shaping, the 3M-step wider network; one seed each) and the observation
# ablation. The four scenarios of issue 23 (mismatched channel, moving target, altitude,
# unknown power) are on the leaderboard with the planners, random and the oracle only: their
# learned entries come with the team-learning issue's training queue (every scenario, three
# seeds, budgets where the curves flatten). Uncomment these lines to train one sparse-reward
# model each at 500,000 steps (about 2 minutes each on a quiet core; not run for this board):
# "models/RSSSearchMismatch-v0/central-sparse-s0 rigid_env/RSSSearchMismatch-v0 central sparse 0 --steps 500000"
# "models/RSSSearchMoving-v0/central-sparse-s0 rigid_env/RSSSearchMoving-v0 central sparse 0 --steps 500000"
# "models/RSSSearchAltitude-v0/central-sparse-s0 rigid_env/RSSSearchAltitude-v0 central sparse 0 --steps 500000"
# "models/RSSSearchUnknownPower-v0/central-sparse-s0 rigid_env/RSSSearchUnknownPower-v0 central sparse 0 --steps 500000"
RUNS=(
  "models/RSSSearch-v0/central-sparse-s0 $SEARCH central sparse 0"
  "models/RSSSearchHarsh-v0/central-sparse-s0 rigid_env/RSSSearchHarsh-v0 central sparse 0 --steps 500000"
  "models/RSSSearchSeparated-v0/central-sparse-s0 rigid_env/RSSSearchSeparated-v0 central sparse 0 --steps 500000"
  "models/RSSSearch-v0/central-rigidity-s0 $SEARCH central rigidity 0"
  "models/RSSSearch-v0/central-fim-s0 $SEARCH central fim 0"
  "models/RSSSearch-v0/central-error-s0 $SEARCH central error 0"
  "models/RSSSearch-v0/central-sparse-s1 $SEARCH central sparse 1"
  "models/RSSSearch-v0/central-rigidity-s1 $SEARCH central rigidity 1"
  "models/RSSSearch-v0/central-fim-s1 $SEARCH central fim 1"
  "models/RSSSearch-v0/central-error-s1 $SEARCH central error 1"
  "models/RSSSearch-v0/central-sparse-s2 $SEARCH central sparse 2"
  "models/RSSSearch-v0/central-rigidity-s2 $SEARCH central rigidity 2"
  "models/RSSSearch-v0/central-fim-s2 $SEARCH central fim 2"
  "models/RSSSearch-v0/central-error-s2 $SEARCH central error 2"
  "models/RSSSearchTeam-v0/shared-sparse-s0 rigid_env/RSSSearchTeam-v0 shared sparse 0 --steps 500000"
  "models/RSSSearch-v0/central-sparse-term-s0 $SEARCH central sparse 0 --terminate-on-success true --steps 500000"
  "models/RSSSearch-v0/central-rigidity-term-s0 $SEARCH central rigidity 0 --terminate-on-success true --steps 500000"
  # issue 21's training queue, in the order it runs (a session's budget may stop it part-way:
  # the runs done are the ones on the leaderboard): MAPPO on both teams (seed 0), MAPPO once on
  # every two-UAV scenario but the paper's, IPPO on the team of 4, then the other seeds. The
  # teams at 5M env steps, the others at 3M (mode mappo|ippo: rigid-env train --algo).
  "models/RSSSearchTeam-v0/mappo-sparse-s0 rigid_env/RSSSearchTeam-v0 mappo sparse 0 --steps 5000000"
  "models/RSSSearchTeam8-v0/mappo-sparse-s0 rigid_env/RSSSearchTeam8-v0 mappo sparse 0 --steps 5000000"
  "models/RSSSearch-v0/mappo-sparse-s0 $SEARCH mappo sparse 0 --steps 3000000"
  "models/RSSSearchHarsh-v0/mappo-sparse-s0 rigid_env/RSSSearchHarsh-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchSeparated-v0/mappo-sparse-s0 rigid_env/RSSSearchSeparated-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchMismatch-v0/mappo-sparse-s0 rigid_env/RSSSearchMismatch-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchMoving-v0/mappo-sparse-s0 rigid_env/RSSSearchMoving-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchAltitude-v0/mappo-sparse-s0 rigid_env/RSSSearchAltitude-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchUnknownPower-v0/mappo-sparse-s0 rigid_env/RSSSearchUnknownPower-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchTeam-v0/ippo-sparse-s0 rigid_env/RSSSearchTeam-v0 ippo sparse 0 --steps 5000000"
  # the fast MAPPO variant (issue 20's 10,000 env steps/s goal): 4 epochs instead of 10, the
  # update on two torch threads (~11,900 env steps/s alone), twice the env steps (trained as
  # 5M, then --resume to 10M)
  "models/RSSSearchTeam-v0/mappo-e4-sparse-s0 rigid_env/RSSSearchTeam-v0 mappo sparse 0 --steps 10000000 --n-epochs 4 --torch-threads 2"
  "models/RSSSearchTeam-v0/mappo-sparse-s1 rigid_env/RSSSearchTeam-v0 mappo sparse 1 --steps 5000000"
  "models/RSSSearchTeam-v0/mappo-sparse-s2 rigid_env/RSSSearchTeam-v0 mappo sparse 2 --steps 5000000"
  # the other two seeds of MAPPO on the two-UAV scenarios (the learned entry on four of them) and
  # of SB3 central PPO (sparse) on the harsh channel and the separated bases, where it is the
  # other method that learns
  "models/RSSSearch-v0/mappo-sparse-s1 $SEARCH mappo sparse 1 --steps 3000000"
  "models/RSSSearch-v0/mappo-sparse-s2 $SEARCH mappo sparse 2 --steps 3000000"
  "models/RSSSearchHarsh-v0/mappo-sparse-s1 rigid_env/RSSSearchHarsh-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchHarsh-v0/mappo-sparse-s2 rigid_env/RSSSearchHarsh-v0 mappo sparse 2 --steps 3000000"
  "models/RSSSearchSeparated-v0/mappo-sparse-s1 rigid_env/RSSSearchSeparated-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchSeparated-v0/mappo-sparse-s2 rigid_env/RSSSearchSeparated-v0 mappo sparse 2 --steps 3000000"
  "models/RSSSearchMoving-v0/mappo-sparse-s1 rigid_env/RSSSearchMoving-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchMoving-v0/mappo-sparse-s2 rigid_env/RSSSearchMoving-v0 mappo sparse 2 --steps 3000000"
  "models/RSSSearchAltitude-v0/mappo-sparse-s1 rigid_env/RSSSearchAltitude-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchAltitude-v0/mappo-sparse-s2 rigid_env/RSSSearchAltitude-v0 mappo sparse 2 --steps 3000000"
  "models/RSSSearchUnknownPower-v0/mappo-sparse-s1 rigid_env/RSSSearchUnknownPower-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchUnknownPower-v0/mappo-sparse-s2 rigid_env/RSSSearchUnknownPower-v0 mappo sparse 2 --steps 3000000"
  "models/RSSSearchMismatch-v0/mappo-sparse-s1 rigid_env/RSSSearchMismatch-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchMismatch-v0/mappo-sparse-s2 rigid_env/RSSSearchMismatch-v0 mappo sparse 2 --steps 3000000"
  "models/RSSSearchHarsh-v0/central-sparse-s1 rigid_env/RSSSearchHarsh-v0 central sparse 1 --steps 500000"
  "models/RSSSearchHarsh-v0/central-sparse-s2 rigid_env/RSSSearchHarsh-v0 central sparse 2 --steps 500000"
  "models/RSSSearchSeparated-v0/central-sparse-s1 rigid_env/RSSSearchSeparated-v0 central sparse 1 --steps 500000"
  "models/RSSSearchSeparated-v0/central-sparse-s2 rigid_env/RSSSearchSeparated-v0 central sparse 2 --steps 500000"
  "models/RSSSearchTeam-v0/ippo-sparse-s1 rigid_env/RSSSearchTeam-v0 ippo sparse 1 --steps 5000000"
  "models/RSSSearchTeam-v0/ippo-sparse-s2 rigid_env/RSSSearchTeam-v0 ippo sparse 2 --steps 5000000"
  # the team of 8's other seeds last: its seed 0 hardly learned at 5M (training return 136 to 140)
  "models/RSSSearchTeam8-v0/mappo-sparse-s1 rigid_env/RSSSearchTeam8-v0 mappo sparse 1 --steps 5000000"
  "models/RSSSearchTeam8-v0/mappo-sparse-s2 rigid_env/RSSSearchTeam8-v0 mappo sparse 2 --steps 5000000"
  # the unknown path-loss exponent (the mismatched channel with the exponent fitted; issue 21's
  # last session): MAPPO, three seeds
  "models/RSSSearchUnknownExponent-v0/mappo-sparse-s0 rigid_env/RSSSearchUnknownExponent-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchUnknownExponent-v0/mappo-sparse-s1 rigid_env/RSSSearchUnknownExponent-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchUnknownExponent-v0/mappo-sparse-s2 rigid_env/RSSSearchUnknownExponent-v0 mappo sparse 2 --steps 3000000"
  # IPPO on the team of 8 (seed 0; the other seeds not yet run)
  "models/RSSSearchTeam8-v0/ippo-sparse-s0 rigid_env/RSSSearchTeam8-v0 ippo sparse 0 --steps 5000000"
  # the team of 8 to 10M env steps (issue 21: its 5M curves still rose): each 5M run continued
  # in a folder of its own (--from: the 5M run's folder copied, checkpoints included, then
  # resumed; on a clone without the 5M checkpoints it trains 10M from the start), so the 5M runs
  # stay on the leaderboard beside them. Seed 0's 5M checkpoints were not kept (an earlier
  # session's machine), so its 10M run trains from the start (~1 h alone on a core here):
  # on the board since the second session of 2026-12-25 (77 s)
  "models/RSSSearchTeam8-v0/mappo-10m-sparse-s1 rigid_env/RSSSearchTeam8-v0 mappo sparse 1 --steps 10000000 --from models/RSSSearchTeam8-v0/mappo-sparse-s1"
  "models/RSSSearchTeam8-v0/mappo-10m-sparse-s2 rigid_env/RSSSearchTeam8-v0 mappo sparse 2 --steps 10000000 --from models/RSSSearchTeam8-v0/mappo-sparse-s2"
  "models/RSSSearchTeam8-v0/mappo-10m-sparse-s0 rigid_env/RSSSearchTeam8-v0 mappo sparse 0 --steps 10000000 --from models/RSSSearchTeam8-v0/mappo-sparse-s0"
  # the search task's learned entry's method (SB3 central PPO, FIM-shaped reward, 1M env steps;
  # picked there with its handoff) on the two-UAV scenarios where no learned entry was ahead
  # with the interval above 0: the separated bases, the moving target, the unknown exponent
  # (issue 21: the best method found, three seeds, on every two-UAV scenario)
  "models/RSSSearchSeparated-v0/central-fim-s0 rigid_env/RSSSearchSeparated-v0 central fim 0"
  "models/RSSSearchMoving-v0/central-fim-s0 rigid_env/RSSSearchMoving-v0 central fim 0"
  "models/RSSSearchUnknownExponent-v0/central-fim-s0 rigid_env/RSSSearchUnknownExponent-v0 central fim 0"
  "models/RSSSearchSeparated-v0/central-fim-s1 rigid_env/RSSSearchSeparated-v0 central fim 1"
  "models/RSSSearchMoving-v0/central-fim-s1 rigid_env/RSSSearchMoving-v0 central fim 1"
  "models/RSSSearchUnknownExponent-v0/central-fim-s1 rigid_env/RSSSearchUnknownExponent-v0 central fim 1"
  "models/RSSSearchSeparated-v0/central-fim-s2 rigid_env/RSSSearchSeparated-v0 central fim 2"
  "models/RSSSearchMoving-v0/central-fim-s2 rigid_env/RSSSearchMoving-v0 central fim 2"
  "models/RSSSearchUnknownExponent-v0/central-fim-s2 rigid_env/RSSSearchUnknownExponent-v0 central fim 2"
  # the same method on the other two-UAV scenarios beyond the paper's, where MAPPO was the entry
  # (queued by issue 21's session of 2026-12-24 night, on the moving target it was ~9 s ahead of
  # MAPPO over seeds; trained in the session of 2026-12-25, the interrupted ones resumed from
  # their checkpoints)
  "models/RSSSearchHarsh-v0/central-fim-s0 rigid_env/RSSSearchHarsh-v0 central fim 0"
  "models/RSSSearchAltitude-v0/central-fim-s0 rigid_env/RSSSearchAltitude-v0 central fim 0"
  "models/RSSSearchUnknownPower-v0/central-fim-s0 rigid_env/RSSSearchUnknownPower-v0 central fim 0"
  "models/RSSSearchHarsh-v0/central-fim-s1 rigid_env/RSSSearchHarsh-v0 central fim 1"
  "models/RSSSearchAltitude-v0/central-fim-s1 rigid_env/RSSSearchAltitude-v0 central fim 1"
  "models/RSSSearchUnknownPower-v0/central-fim-s1 rigid_env/RSSSearchUnknownPower-v0 central fim 1"
  "models/RSSSearchHarsh-v0/central-fim-s2 rigid_env/RSSSearchHarsh-v0 central fim 2"
  "models/RSSSearchAltitude-v0/central-fim-s2 rigid_env/RSSSearchAltitude-v0 central fim 2"
  "models/RSSSearchUnknownPower-v0/central-fim-s2 rigid_env/RSSSearchUnknownPower-v0 central fim 2"
  # IPPO's other seeds on the team of 8 (issue 21: three seeds of each method on the teams)
  "models/RSSSearchTeam8-v0/ippo-sparse-s1 rigid_env/RSSSearchTeam8-v0 ippo sparse 1 --steps 5000000"
  "models/RSSSearchTeam8-v0/ippo-sparse-s2 rigid_env/RSSSearchTeam8-v0 ippo sparse 2 --steps 5000000"
  # SB3 shared PPO's other seeds on the team of 4, at seed 0's budget (500k env steps; issue 21:
  # three seeds of each method on the teams; started in the first session of 2026-12-25 beside
  # the suite's evaluation, which slowed them to ~150 env steps/s, resumed from their checkpoints
  # in the next), and three seeds on the team of 8 at the same 500k env steps and options (no
  # agent identity, as on the team of 4). Not MAPPO's 5M: at ~500 env steps/s here (eight slots
  # per env step) that is ~3 h per seed, for a method 30-60 s behind MAPPO on validation; the
  # returns on the team of 4 are flat from 300k to 500k env steps (150-154)
  "models/RSSSearchTeam-v0/shared-sparse-s1 rigid_env/RSSSearchTeam-v0 shared sparse 1 --steps 500000"
  "models/RSSSearchTeam-v0/shared-sparse-s2 rigid_env/RSSSearchTeam-v0 shared sparse 2 --steps 500000"
  "models/RSSSearchTeam8-v0/shared-sparse-s0 rigid_env/RSSSearchTeam8-v0 shared sparse 0 --steps 500000"
  "models/RSSSearchTeam8-v0/shared-sparse-s1 rigid_env/RSSSearchTeam8-v0 shared sparse 1 --steps 500000"
  "models/RSSSearchTeam8-v0/shared-sparse-s2 rigid_env/RSSSearchTeam8-v0 shared sparse 2 --steps 500000"
  # SB3 central PPO on the team of 4 (issue 21: "central where its action space allows";
  # MultiDiscrete([41] * 4)), FIM-shaped as on the two-UAV scenarios, 1M env steps, three seeds
  # (an earlier 1.5M-step sparse run, not kept, reached 76 s against random's 74)
  "models/RSSSearchTeam-v0/central-fim-s0 rigid_env/RSSSearchTeam-v0 central fim 0"
  "models/RSSSearchTeam-v0/central-fim-s1 rigid_env/RSSSearchTeam-v0 central fim 1"
  "models/RSSSearchTeam-v0/central-fim-s2 rigid_env/RSSSearchTeam-v0 central fim 2"
  # SB3 central PPO on the team of 8 (MultiDiscrete([41] * 8)), as on the team of 4: FIM-shaped,
  # 1M env steps, three seeds
  "models/RSSSearchTeam8-v0/central-fim-s0 rigid_env/RSSSearchTeam8-v0 central fim 0"
  "models/RSSSearchTeam8-v0/central-fim-s1 rigid_env/RSSSearchTeam8-v0 central fim 1"
  "models/RSSSearchTeam8-v0/central-fim-s2 rigid_env/RSSSearchTeam8-v0 central fim 2"
  # the team of 4's SB3 central runs were still improving at 1M (task return per 200k window
  # 150-153 at 200-400k, 156-157 at 800k-1M): continued to 3M env steps in folders of their own
  # (--from, as the team of 8's MAPPO 10M runs), the 1M runs kept
  "models/RSSSearchTeam-v0/central-fim-3m-s0 rigid_env/RSSSearchTeam-v0 central fim 0 --steps 3000000 --from models/RSSSearchTeam-v0/central-fim-s0"
  "models/RSSSearchTeam-v0/central-fim-3m-s1 rigid_env/RSSSearchTeam-v0 central fim 1 --steps 3000000 --from models/RSSSearchTeam-v0/central-fim-s1"
  "models/RSSSearchTeam-v0/central-fim-3m-s2 rigid_env/RSSSearchTeam-v0 central fim 2 --steps 3000000 --from models/RSSSearchTeam-v0/central-fim-s2"
  # the team of 8 under the harsh channel's 8 dB shadowing (issue 21: the team of 8 at 5 dB
  # separates methods little, the oracle 5 s [-5, 11] ahead of FIM; a planner-only probe on 100
  # episodes put the oracle 22 s ahead of FIM under 8 dB; the design stage's 250, 23 s): MAPPO,
  # the method that learned the team of 8, three seeds at 3M env steps first
  "models/RSSSearchTeam8Harsh-v0/mappo-sparse-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 0 --steps 3000000"
  "models/RSSSearchTeam8Harsh-v0/mappo-sparse-s1 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 1 --steps 3000000"
  "models/RSSSearchTeam8Harsh-v0/mappo-sparse-s2 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 2 --steps 3000000"
  # IPPO, and MAPPO reading the likelihood image (the posterior may matter more under 8 dB),
  # seed 0 each (114 and 123 s on the board: behind MAPPO's vector observation)
  "models/RSSSearchTeam8Harsh-v0/ippo-sparse-s0 rigid_env/RSSSearchTeam8Harsh-v0 ippo sparse 0 --steps 3000000"
  "models/RSSSearchTeam8Harsh-v0/mappo-likelihood-sparse-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 0 --steps 3000000 --observation likelihood"
  # the discount (MAPPO's is the reward's gamma, 0.99: a horizon of ~100 epochs, shorter than
  # the team's T80 under 8 dB, ~105 s) at 0.995, seed 0 (queued in the session of 2026-12-25,
  # second); on 100 validation episodes it was 98 s against seed 0's 106 at 0.99, so seeds 1
  # and 2 followed (the board: 97, 96, 102 s against 107, 107, 109; docs/method.md 8b)
  "models/RSSSearchTeam8Harsh-v0/mappo-g995-sparse-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 0 --steps 3000000 --reward-gamma 0.995"
  "models/RSSSearchTeam8Harsh-v0/mappo-g995-sparse-s1 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 1 --steps 3000000 --reward-gamma 0.995"
  "models/RSSSearchTeam8Harsh-v0/mappo-g995-sparse-s2 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 2 --steps 3000000 --reward-gamma 0.995"
  # the FIM-shaped reward (the team of 4's best method's; 94 s) and the privileged error
  # potential (kind "error", docs/method.md section 6: a signal at every epoch where the sparse
  # reward pays only inside 50 m; 113 s), seed 0 each at 0.99
  "models/RSSSearchTeam8Harsh-v0/mappo-fim-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo fim 0 --steps 3000000"
  "models/RSSSearchTeam8Harsh-v0/mappo-error-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo error 0 --steps 3000000"
  # the FIM shaping at discount 0.995, the two that helped here combined, seeds 0-2 (92, 103,
  # 103 s; validation 103, 106, 102: no faster than the sparse reward at 0.995)
  "models/RSSSearchTeam8Harsh-v0/mappo-g995-fim-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo fim 0 --steps 3000000 --reward-gamma 0.995"
  "models/RSSSearchTeam8Harsh-v0/mappo-g995-fim-s1 rigid_env/RSSSearchTeam8Harsh-v0 mappo fim 1 --steps 3000000 --reward-gamma 0.995"
  "models/RSSSearchTeam8Harsh-v0/mappo-g995-fim-s2 rigid_env/RSSSearchTeam8Harsh-v0 mappo fim 2 --steps 3000000 --reward-gamma 0.995"
  # the issue's three seeds of each method on the teams, here as on the team of 8 (queued in the
  # first session of 2026-12-25 evening): IPPO's seeds 1-2 at seed 0's options (3M env steps,
  # 0.99), SB3 central PPO (FIM-shaped, 1M env steps) and SB3 shared PPO (sparse, 500k env steps)
  # at the team of 8's options, seeds 0-2 each (IPPO 114, 113, 122 s; central 128, 136, 132;
  # shared 133, 175, 156: both SB3 methods behind random's 123)
  "models/RSSSearchTeam8Harsh-v0/ippo-sparse-s1 rigid_env/RSSSearchTeam8Harsh-v0 ippo sparse 1 --steps 3000000"
  "models/RSSSearchTeam8Harsh-v0/ippo-sparse-s2 rigid_env/RSSSearchTeam8Harsh-v0 ippo sparse 2 --steps 3000000"
  "models/RSSSearchTeam8Harsh-v0/central-fim-s0 rigid_env/RSSSearchTeam8Harsh-v0 central fim 0"
  "models/RSSSearchTeam8Harsh-v0/central-fim-s1 rigid_env/RSSSearchTeam8Harsh-v0 central fim 1"
  "models/RSSSearchTeam8Harsh-v0/central-fim-s2 rigid_env/RSSSearchTeam8Harsh-v0 central fim 2"
  "models/RSSSearchTeam8Harsh-v0/shared-sparse-s0 rigid_env/RSSSearchTeam8Harsh-v0 shared sparse 0 --steps 500000"
  "models/RSSSearchTeam8Harsh-v0/shared-sparse-s1 rigid_env/RSSSearchTeam8Harsh-v0 shared sparse 1 --steps 500000"
  "models/RSSSearchTeam8Harsh-v0/shared-sparse-s2 rigid_env/RSSSearchTeam8Harsh-v0 shared sparse 2 --steps 500000"
  # the discount once more (the first session of 2026-12-25 evening): 0.995 moved MAPPO 107.7 ->
  # 98.3 s over three seeds here; 0.998 (a horizon of ~500 epochs, past the 200-epoch episode),
  # seed 0: 95 s, validation 105 (seed 0 at 0.995: 97 / 105), so no second seed yet
  "models/RSSSearchTeam8Harsh-v0/mappo-g998-sparse-s0 rigid_env/RSSSearchTeam8Harsh-v0 mappo sparse 0 --steps 3000000 --reward-gamma 0.998"
  # the likelihood image through a CNN (issue 21; --features cnn, rigid_env/agents/extractors.py):
  # the observation ablation's likelihood runs with the image read by two convolutions instead of
  # the MLP (ablation/models, beside central-fim-likelihood-s*)
  "ablation/models/central-fim-cnn-s0 $SEARCH central fim 0 ${CNN[*]}"
  "ablation/models/central-fim-cnn-s1 $SEARCH central fim 1 ${CNN[*]}"
  "ablation/models/central-fim-cnn-s2 $SEARCH central fim 2 ${CNN[*]}"
  # accuracy after success (issue 21): the sparse reward plus the per-epoch accuracy term
  # (--reward-w-accuracy, docs/method.md section 6), on the search task, 1M env steps
  "models/RSSSearch-v0/central-sparse-acc-s0 $SEARCH central sparse 0 --reward-w-accuracy 0.2"
  "models/RSSSearch-v0/mappo-sparse-acc-s0 $SEARCH mappo sparse 0 --steps 3000000 --reward-w-accuracy 0.5 --reward-accuracy-scale-m 2"
  "ablation/models/central-fim-g995-s0 $SEARCH central fim 0 --reward-gamma 0.995"
  "ablation/models/central-fim-ent0-s0 $SEARCH central fim 0 --ent-coef 0.0"
  "ablation/models/central-error-w5-s0 $SEARCH central error 0 --reward-w-shaping 5"
  "ablation/models/central-fim-likelihood-s0 $SEARCH central fim 0 ${LIKELIHOOD[*]}"
  "ablation/models/central-fim-likelihood-s1 $SEARCH central fim 1 ${LIKELIHOOD[*]}"
  "ablation/models/central-fim-likelihood-s2 $SEARCH central fim 2 ${LIKELIHOOD[*]}"
  "ablation/models/central-fim-3m-s0 $SEARCH central fim 0 ${LONG[*]}"
)
train_one() {
  local name=$1 scenario=$2 mode=$3 reward=$4 seed=$5 dir=$OUT/$1
  shift 5
  if [[ -f $dir/model.zip || -f $dir/model.pt ]]; then echo "done: $name"; return; fi
  mkdir -p "$(dirname "$dir")"
  local steps=$STEPS from="" args=()
  while [[ $# -gt 0 ]]; do # --steps N: this run's env steps (default STEPS); --from RUN: see above
    if [[ $1 == --steps ]]; then steps=$2; shift 2
    elif [[ $1 == --from ]]; then from=$OUT/$2; shift 2
    else args+=("$1"); shift; fi
  done
  if [[ -n $from && ! -e $dir ]]; then
    [[ -f $from/config.json ]] || { echo "failed: $name (--from $from: no run there)"; return 1; }
    mkdir -p "$dir"
    cp "$from/config.json" "$from/curves.csv" "$dir/"
    if [[ -d $from/checkpoints ]]; then cp -r "$from/checkpoints" "$dir/"; fi
  fi
  # --timesteps counts env steps in both modes (the shared run's SB3 counts 4 per env step;
  # its model here was trained, by the earlier CLI, with --timesteps 2000000 in SB3's count)
  if [[ -f $dir/config.json ]]; then
    rigid-env train --out "$dir" --resume --timesteps "$steps" --no-progress
  elif [[ $mode == mappo || $mode == ippo ]]; then
    # MAPPO/IPPO (extra marl) with MarlConfig's defaults (512 envs x 32 steps, 10 epochs of
    # minibatches of 2,048, Adam 5e-4, episodes that run the horizon; docs/method.md 8b)
    rigid-env train --algo "$mode" --scenario "$scenario" --reward "$reward" --seed "$seed" \
      --timesteps "$steps" --checkpoint-every 500000 --out "$dir" --no-progress "${args[@]}"
  else
    rigid-env train --scenario "$scenario" --mode "$mode" --reward "$reward" --seed "$seed" --timesteps "$steps" \
      --n-envs 16 --n-steps 128 --checkpoint-every 200000 --terminate-on-success false \
      --out "$dir" --no-progress "${args[@]}"
  fi > "$dir.log" 2>&1 || { echo "failed: $name (see $dir.log)"; return 1; }
  echo "trained: $name"
}
export -f train_one
export OUT STEPS
if [[ $stage == train || $stage == all ]]; then
  # ONLY=<regex>: train only the runs whose folder matches (e.g. ONLY='Team-v0/mappo')
  printf '%s\n' "${RUNS[@]}" | grep -E -- "^[^ ]*(${ONLY:-.})" |
    xargs -P "$JOBS" -L 1 bash -c 'train_one "$@"' _
fi
# every registered scenario, and every one with a trained run under $MODELS, as --scenario flags:
# a resumed suite or selection appends a scenario registered (or trained) since
all_scenarios() { python -c 'import rigid_env; print(" ".join("--scenario " + s for s in rigid_env.SCENARIOS))'; }
trained_scenarios() {
  python -c 'import sys; from rigid_env import SCENARIOS; from rigid_env.evaluation.suite import model_policies
print(" ".join("--scenario " + s for s in SCENARIOS if model_policies(sys.argv[1], s)))' "$MODELS"
}
# select after the last training has ended: a run that finishes between select and evaluate
# makes the suite refuse the selection (its runs differ from the models folder's), rightly
if [[ $stage == select || $stage == all ]]; then
  # every run of each scenario on 250 validation episodes (base seed 2, none of the leaderboard's;
  # 100 until issue 21's last session, grown on --resume: the stored 100 kept, 150 added):
  # the run of the lowest validation T80 is picked, then also evaluated handing off to the FIM
  # planner once the estimate's Cramer-Rao radius is at most 50 m (<run>+fim; issue 21,
  # accuracy after success), and the lower validation T80 of the two is the scenario's learned
  # entry on the leaderboard (the suite evaluates the variant too)
  if [[ -f $SELECTION/select.json ]]; then sel=(--resume); else sel=(--models $MODELS); fi
  # shellcheck disable=SC2046 # the flags split on purpose
  rigid-env select --out $SELECTION --episodes 250 --handoff fim --workers 2 --no-progress \
    $(trained_scenarios) "${sel[@]}"
fi
if [[ $stage == evaluate || $stage == all ]]; then
  # resumed: only what is missing runs (a model trained since is appended to its scenario's
  # policies, a scenario registered since to the scenarios); FORCE=1 starts afresh
  if [[ -f $OUT/suite.json && -z ${FORCE:-} ]]; then resume=(--resume); else resume=(--force); fi
  # --selection may be added on --resume (it changes the comparison, no episode)
  if [[ -d $SELECTION ]]; then resume+=(--selection $SELECTION); fi
  # shellcheck disable=SC2046 # the flags split on purpose
  rigid-env suite --out $OUT --models $MODELS --episodes 250 --workers 2 --no-progress \
    $(all_scenarios) "${resume[@]}"
fi
if [[ $stage == ablation || $stage == all ]]; then
  # the observation ablation on the search task: the likelihood-image models beside the vector
  # ones of the same shaping and budget, on the suite's episode seeds (the same episodes)
  # (the CNN runs, trained later, appended on --resume: only their episodes run)
  pol=()
  for s in 0 1 2; do
    pol+=(--policy "fim-s$s=ppo:$MODELS/RSSSearch-v0/central-fim-s$s/model.zip")
    pol+=(--policy "fim-likelihood-s$s=ppo:$ABLATION/models/central-fim-likelihood-s$s/model.zip")
  done
  for run in central-fim-g995-s0 central-fim-ent0-s0 central-error-w5-s0 central-fim-3m-s0; do
    pol+=(--policy "${run#central-}=ppo:$ABLATION/models/$run/model.zip")
  done
  for s in 0 1 2; do
    pol+=(--policy "fim-cnn-s$s=ppo:$ABLATION/models/central-fim-cnn-s$s/model.zip")
  done
  if [[ -d $ABLATION/episodes ]]; then
    rigid-env evaluate --resume --out "$ABLATION" "${pol[@]}" --no-progress
  else
    rigid-env evaluate "${pol[@]}" --scenario $SEARCH --episodes 250 --timing-episodes 0 \
      --workers 2 --no-progress --force --out "$ABLATION"
  fi
fi
if [[ $stage == accuracy || $stage == all ]]; then
  # accuracy after success (issue 21): each team's and the search task's MAPPO run (seed 0) with
  # and without the handoff to the FIM planner once the estimate's Cramer-Rao radius is at most
  # 50 m (rigid_env/agents/handoff.py; the radius picked on validation episodes), beside FIM, on
  # the leaderboard's own 250 episodes (base seed 0), so their T80 and final RMSE compare with
  # the board's. On the search task also every seed of the two methods whose runs were the
  # learned entry (MAPPO and SB3 central PPO with the FIM shaping) with the handoff, appended
  # (--resume --policy): the mean over seeds of the method as picked (<run>+fim), where the
  # board's methods table has the picked seed's variant only
  for slug in RSSSearch-v0 RSSSearchTeam-v0 RSSSearchTeam8-v0; do
    run=$MODELS/$slug/mappo-sparse-s0
    [[ -f $run/model.pt ]] || { echo "accuracy: no $run/model.pt yet, skipped"; continue; }
    dir=$OUT/accuracy/$slug
    pol=(--policy "mappo=marl:path=$run" --policy "mappo+fim=marl:path=$run,handoff=fim"
      --policy fim)
    if [[ $slug == RSSSearch-v0 ]]; then
      for s in 1 2; do
        pol+=(--policy "mappo-s$s+fim=marl:path=$MODELS/$slug/mappo-sparse-s$s,handoff=fim")
      done
      for s in 0 1 2; do
        pol+=(--policy "central-fim-s$s+fim=ppo:path=$MODELS/$slug/central-fim-s$s/model.zip,handoff=fim")
      done
    fi
    if [[ -d $dir/episodes ]]; then
      rigid-env evaluate --resume --out "$dir" "${pol[@]}" --no-progress
    else
      rigid-env evaluate --scenario "rigid_env/$slug" "${pol[@]}" --episodes 250 \
        --timing-episodes 0 --workers 2 --no-progress --force --out "$dir"
    fi
  done
fi
if [[ $stage == heldout || $stage == all ]]; then
  # the leaderboard without a selection picks the best of 14 search-task runs on its own episodes,
  # which favours the pick: the three runs tied best there (T80 45 s), the oracle and the best
  # planner (FIM) again on 250 other episodes (base seed 1, HELDOUT_BASE_SEED), to see how much
  # of the lead survives
  HELDOUT=$OUT/heldout
  if [[ -d $HELDOUT/episodes ]]; then
    rigid-env evaluate --resume --out "$HELDOUT" --no-progress
  else
    pol=(--policy oracle --policy fim)
    for run in central-rigidity-s1 central-fim-s0 central-sparse-term-s0; do
      pol+=(--policy "ppo-$run=ppo:$MODELS/RSSSearch-v0/$run/model.zip")
    done
    rigid-env evaluate "${pol[@]}" --scenario $SEARCH --seed 1 --episodes 250 --timing-episodes 0 \
      --workers 2 --no-progress --force --out "$HELDOUT"
  fi
fi
if [[ $stage == design || $stage == all ]]; then
  # why rigid_env/RSSSearchTeam8Harsh-v0 (issue 21): the team of 8 under variants of its design,
  # the reference policies only (no training), 250 episodes on the selection's validation base
  # seed 2 (none of the leaderboard's). At 5 dB the oracle, FIM and random end close together
  # (the team of 8's eight UAVs collect enough measurements wherever they fly); the variant in
  # which the oracle leads the planners most became the registered scenario
  DESIGN=$OUT/design/team8
  pol=(--policy oracle --policy fim --policy rsv --policy random)
  design_one() { # <name> <evaluate options...>: resumed where it has its per-episode files
    local dir=$DESIGN/$1; shift
    if [[ -d $dir/episodes ]]; then rigid-env evaluate --resume --out "$dir" --no-progress
    else rigid-env evaluate "${pol[@]}" --episodes 250 --seed 2 --timing-episodes 0 --workers 2 \
      --no-progress --out "$dir" "$@"; fi
  }
  T8=(--scenario rigid_env/RSSSearchTeam8-v0)
  design_one team8 "${T8[@]}"
  design_one team8-800m-square "${T8[@]}" --target-region-m '[-400, 400, -400, 400]'
  design_one team8-1600m-square "${T8[@]}" --target-region-m '[-800, 800, -800, 800]' --horizon-epochs 300
  design_one team8-two-bases "${T8[@]}" --start-positions-m \
    '[[-300, -300], [-300, -300], [-300, -300], [-300, -300], [300, 300], [300, 300], [300, 300], [300, 300]]'
  design_one team8-8db "${T8[@]}" --shadowing-std-db 8
fi
if [[ $stage == curves || $stage == all ]]; then
  # the training curves of every run (issue 21), one figure per scenario and one of the
  # ablation's models: a label per configuration (the run's name without its seed, -s<N>), its
  # seeds averaged, the band from min to max; against env steps, so the central, shared and
  # multi-agent runs share the axis (rigid-env curves; the final values in the .json beside)
  for dir in "$MODELS"/*/ "$ABLATION/models/"; do
    runs=()
    for run in "$dir"*/; do
      # finished runs only (the board's): a run in progress or interrupted has a curves.csv
      # that stops part-way (rigid-env curves draws it if asked; the committed figures do not)
      [[ -f $run/curves.csv && ( -f $run/model.zip || -f $run/model.pt ) ]] || continue
      name=$(basename "$run")
      runs+=("${name%-s[0-9]*}=${run%/}")
    done
    [[ ${#runs[@]} -gt 0 ]] || continue
    if [[ $dir == "$ABLATION/models/" ]]; then slug=ablation; else slug=$(basename "$dir"); fi
    rigid-env curves --run "${runs[@]}" --out "$OUT/curves/$slug.png" --json "$OUT/curves/$slug.json" \
      --title "$slug: training curves, mean over seeds, band = min to max"
  done
fi
if [[ $stage == readme || $stage == all ]]; then
  # the project README's suite table is overview.md (written by rigid-env suite), spliced
  # between its suite-overview markers (tests/test_contributing.py checks that they agree)
  python - "$OUT/overview.md" README.md <<'PY'
import sys
from pathlib import Path

table, readme = Path(sys.argv[1]).read_text().strip(), Path(sys.argv[2])
begin, end = "<!-- suite-overview:begin -->", "<!-- suite-overview:end -->"
text = readme.read_text()
head, rest = text.split(begin, 1)
_, tail = rest.split(end, 1)
readme.write_text(f"{head}{begin}\n{table}\n{end}{tail}")
PY
fi
