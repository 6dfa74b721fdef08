#!/bin/bash
cd /work/main
for s in handcrafted random; do for t in eval_cyl_mid eval_bowl_large eval_mix_all; do
  RAYON_NUM_THREADS=1 /work/runs/i18c/metatamp eval --strategy $s --objects 3 --task $t --problems 20 --seed 7 --max-effort per-object:15 --timeout 30 --json /work/runs/i18c/new_${s}_$t.json > /dev/null 2>&1
done; done
echo done
