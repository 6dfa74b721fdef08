#!/usr/bin/env bash
# Pre-registered evaluation (results.md, "one set of grasp and place networks per object kind"): problem seed 12, 100 per task.
set -euo pipefail
cd /work/main
export METATAMP=/work/runs/bin20/metatamp RAYON_NUM_THREADS=1 PROBLEM_SEED=12 PROBLEMS=100 ADAPTED_DIR=/work/runs/route/adapted
out=docs/data/issue14/route
mkdir -p $out $ADAPTED_DIR
what=${1:-base}
if [ "$what" = base ]; then
for strat in handcrafted random; do
  for task in eval_cyl_mid eval_bowl_large eval_mix_all; do
    $METATAMP eval --strategy $strat --objects 3 --task $task --problems 100 --seed 12 --max-effort per-object:15 --timeout 10 --json $out/${strat}3_eval_${task}.json --quiet
  done
done
tools/eval_learned.sh /work/runs/route/kb/ad3_10k_s3.json 3 $out/kindblind3_10k_s3
for s in 0 1 2; do tools/eval_learned.sh /work/runs/route/kb/ad3_s${s}_15k.json 3 $out/kindblind3_15k_s$s; done
else
for s in 0 1; do
  DOMAIN=/work/runs/route/tabletop_route.rhai tools/eval_learned.sh /work/runs/route/route3_s$s.json 3 $out/route3_10k_s$s
  DOMAIN=/work/runs/route/tabletop_route.rhai tools/eval_learned.sh /work/runs/route/untrained_route3_s$s.json 3 $out/untrained_route3_s$s
done
fi
echo ALL DONE
