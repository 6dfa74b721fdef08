#!/usr/bin/env bash
# Pre-registered (results.md, "the kind-routed sets carried to five objects"): seeds given as arguments.
set -euo pipefail
cd /work/runs/route
M=/work/runs/bin20/metatamp
export RAYON_NUM_THREADS=1
for s in "$@"; do
  $M meta-train --domain tabletop_route.rhai --learner ad --objects 5 --iters 0 --seed $s --warm-start route3_s$s.json --warm-start-inputs-at 44 --out zs_route5_s$s.json --force > zs_route5_s$s.log 2>&1
done
for s in "$@"; do
  ( $M meta-train --domain tabletop_route.rhai --learner ad --objects 5 --iters 10000 --eval-every 2000 --eval-problems 10 --seed $s \
      --warm-start route3_s$s.json --warm-start-inputs-at 44 --checkpoint-every 1000 --out route5_s$s.json > route5_s$s.log 2>&1; echo "5obj seed $s rc $?" >> done.txt ) &
done
wait
