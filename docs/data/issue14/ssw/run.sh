#!/bin/bash
# Pre-registered in docs/results.md, "SS from competent networks".
set -x
cd /work/main
export METATAMP=/work/runs/bin17/metatamp DOMAIN=/tmp/tt17.rhai PROBLEM_SEED=9 PROBLEMS=50 RAYON_NUM_THREADS=1
C=/work/runs/long3/ad3_s0.mig.json
echo "$(date -u +%T) A start"
tools/eval_learned.sh $C 3 /work/runs/ssw/ssA_s0 ss > /work/runs/ssw/A.log 2>&1
echo "$(date -u +%T) B train"
$METATAMP meta-train --domain $DOMAIN --learner ss --warm-start $C --objects 3 --iters 500 --seed 0 --quiet --out /work/runs/ssw/ssw3_s0.json > /work/runs/ssw/B_train.log 2>&1
echo "$(date -u +%T) B eval"
tools/eval_learned.sh /work/runs/ssw/ssw3_s0.json 3 /work/runs/ssw/ssB_s0 ss > /work/runs/ssw/B.log 2>&1
echo "$(date -u +%T) done"
