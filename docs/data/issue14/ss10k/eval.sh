#!/usr/bin/env bash
# Pre-registered evaluation of SS at 10^4 iterations at three objects
# (results.md, "Pre-registered: SS at the paper's 10⁴ iterations at three
# objects"): problem seed 12, 100 problems per evaluation task, SS deployment.
#   eval.sh base          hand-crafted re-run on the same problems
#   eval.sh ss SEED...    the trained set and its untrained set of each seed
#   eval.sh cont SEED...  the same runs continued towards 10^4 ("Pre-registered:
#                         the two SS runs continued towards 10⁴")
set -euo pipefail
cd /work/main
what=$1; shift
out=docs/data/issue14/ss10k
export METATAMP=/work/runs/bin/metatamp RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1} PROBLEM_SEED=12 PROBLEMS=100 ADAPTED_DIR=/work/runs/ss10k/adapted
mkdir -p $out $ADAPTED_DIR
if [ "$what" = base ]; then
  for task in eval_cyl_mid eval_bowl_large eval_mix_all; do
    $METATAMP eval --strategy handcrafted --objects 3 --task $task --problems 100 --seed 12 --max-effort per-object:15 --timeout 10 --json $out/handcrafted3_eval_${task}.json --quiet
  done
elif [ "$what" = cont ]; then
  for s in "$@"; do
    tools/eval_learned.sh /work/runs/ss10k/ss3_s${s}_cont.json 3 $out/ss3_cont_s$s ss
  done
else
  for s in "$@"; do
    tools/eval_learned.sh /work/runs/ss10k/ss3_s$s.json 3 $out/ss3_10k_s$s ss
    tools/eval_learned.sh /work/runs/ss10k/untrained_ss3_s$s.json 3 $out/untrained_ss3_s$s ss
  done
fi
echo ALL DONE
