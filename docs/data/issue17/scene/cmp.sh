#!/bin/bash
# Issue 17, the scene is the domain's: the tabletop tables declared by the
# script instead of built into the engine. Runs one binary on the same
# problems; compare.py then compares before/ with after/ problem by problem.
# usage: cmp.sh BINARY TABLETOP_SCRIPT OUT_DIR
set -e
bin=$1; tt=$2; out=$3
mkdir -p "$out"
for s in handcrafted random; do
  for t in eval_cyl_mid eval_bowl_large eval_mix_all; do
    RAYON_NUM_THREADS=1 "$bin" eval --domain "$tt" --strategy $s --objects 3 --task $t --problems 50 --seed 7 --max-effort per-object:15 --timeout 10 --json "$out/tabletop_${s}_$t.json" > /dev/null 2>&1
  done
  for t in eval_mix_all eval_high; do
    RAYON_NUM_THREADS=1 "$bin" eval --domain domains/shelf.rhai --strategy $s --objects 2 --task $t --problems 50 --seed 7 --max-effort per-object:15 --timeout 10 --json "$out/shelf_${s}_$t.json" > /dev/null 2>&1
  done
done
echo "done $out"
