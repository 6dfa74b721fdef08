#!/usr/bin/env bash
# Pre-registered evaluations of the kind-routed sets (results.md, "one set of
# grasp and place networks per object kind" and "the kind-routed sets carried
# to five objects"):
#   eval.sh 3 base | eval.sh 3 routed SEED...   problem seed 12, 100 per task
#   eval.sh 5 base | eval.sh 5 routed SEED...   problem seed 13, 50 per task
set -euo pipefail
cd /work/main
n=$1; what=$2; shift 2
case $n in
  3) pseed=12; per=100; out=docs/data/issue14/route ;;
  5) pseed=13; per=50; out=docs/data/issue14/route5 ;;
  *) echo "objects: 3 or 5" >&2; exit 2 ;;
esac
export METATAMP=/work/runs/bin20/metatamp RAYON_NUM_THREADS=${RAYON_NUM_THREADS:-1} PROBLEM_SEED=$pseed PROBLEMS=$per ADAPTED_DIR=/work/runs/route/adapted
mkdir -p $out $ADAPTED_DIR
if [ "$what" = base ]; then
  for strat in handcrafted random; do
    for task in eval_cyl_mid eval_bowl_large eval_mix_all; do
      $METATAMP eval --strategy $strat --objects $n --task $task --problems $per --seed $pseed --max-effort per-object:15 --timeout 10 --json $out/${strat}${n}_eval_${task}.json --quiet
    done
  done
  if [ $n = 3 ]; then
    tools/eval_learned.sh /work/runs/route/kb/ad3_10k_s3.json 3 $out/kindblind3_10k_s3
    for s in 0 1 2; do tools/eval_learned.sh /work/runs/route/kb/ad3_s${s}_15k.json 3 $out/kindblind3_15k_s$s; done
  else
    for s in 0 1 2; do tools/eval_learned.sh /work/runs/route/kb5/warm10k5_s$s.json 5 $out/kindblind5_warm10k_s$s; done
  fi
else
  export DOMAIN=/work/runs/route/tabletop_route.rhai
  for s in "$@"; do
    if [ $n = 3 ]; then
      tools/eval_learned.sh /work/runs/route/route3_s$s.json 3 $out/route3_10k_s$s
      tools/eval_learned.sh /work/runs/route/untrained_route3_s$s.json 3 $out/untrained_route3_s$s
    else
      tools/eval_learned.sh /work/runs/route/route5_s$s.json 5 $out/route5_10k_s$s
      tools/eval_learned.sh /work/runs/route/zs_route5_s$s.json 5 $out/zeroshot_route5_s$s
    fi
  done
fi
echo ALL DONE
