#!/usr/bin/env bash
# The README's main job: both baselines of the paper (random conditional
# sampler, hand-crafted specializers) on the tabletop domain's evaluation tasks,
# at 3 and 5 objects, under the paper's 30 s timeout and under the
# compute-comparable search-effort budget. Writes JSON reports under out/.
# Env: PROBLEMS (default 20), METATAMP (default target/release/metatamp).
set -euo pipefail
cd "$(dirname "$0")/.."
M=${METATAMP:-target/release/metatamp}
N=${PROBLEMS:-20}
mkdir -p out
echo "metatamp main job: $N problems per row, eval tasks of domains/tabletop.rhai, planner rrt-connect"
for budget in "paper 30 s timeout|--timeout 30" "compute-comparable: effort <= 15/object, 10 s|--timeout 10 --max-effort per-object:15"; do
  label=${budget%%|*}; flags=${budget#*|}
  echo
  echo "== $label =="
  for n in 3 5; do
    for s in random handcrafted; do
      # shellcheck disable=SC2086
      "$M" eval --strategy "$s" --objects "$n" --problems "$N" $flags --quiet \
        --json "out/eval-$s-$n-$(echo "$label" | cut -c1-5 | tr -c 'a-z0-9\n' '_').json"
    done
  done
done
