#!/usr/bin/env bash
set -euo pipefail
cd /work/runs/route
M=/work/runs/bin20/metatamp
export RAYON_NUM_THREADS=1
for s in 0 1; do
  $M meta-train --domain tabletop_route.rhai --learner ad --objects 3 --iters 0 --seed $s --out untrained_route3_s$s.json --force > untrained_s$s.log 2>&1
done
for s in 0 1; do
  ( $M meta-train --domain tabletop_route.rhai --learner ad --objects 3 --iters 10000 --eval-every 2000 --eval-problems 10 --seed $s --checkpoint-every 1000 --out route3_s$s.json > route3_s$s.log 2>&1; echo "seed $s rc $?" >> done.txt ) &
done
wait
