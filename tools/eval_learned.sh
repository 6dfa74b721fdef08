#!/usr/bin/env bash
# Table 1's protocol for one learned row: deploy a meta-trained checkpoint on
# each evaluation task (`metatamp adapt`, 10 batches, seed 7), then evaluate
# the adapted set on that task's 50 problems (problem seed 7, effort <= 15
# per object, 10 s cap), writing PREFIX_eval_TASK.json (read by
# tools/table_rows.py).
#
#   tools/eval_learned.sh CHECKPOINT OBJECTS PREFIX [LEARNER]
#
# METATAMP (default target/release/metatamp) names the binary; DOMAIN (default
# domains/tabletop.rhai) the domain script the checkpoint was trained on;
# BATCHES (default 10) the deployment batches; PROBLEMS (default 50) the problems
# per task; PROBLEM_SEED (default 7) the
# evaluation problems (100 for tuning); ADAPT_ARGS adds arguments to `adapt` (e.g. "--batch-samples 1", the old
# deployment) and EVAL_ARGS to `eval` (e.g. "--timeout 30"). The adapted sets
# (megabytes each) go to ADAPTED_DIR (default: PREFIX's folder).
set -euo pipefail
ckpt=$1; n=$2; prefix=$3; learner=${4:-ad}
M=${METATAMP:-target/release/metatamp}
D=${DOMAIN:-domains/tabletop.rhai}
adapted="${ADAPTED_DIR:-$(dirname "$prefix")}/$(basename "$prefix")"
for task in eval_cyl_mid eval_bowl_large eval_mix_all; do
    # shellcheck disable=SC2086
    "$M" adapt --domain "$D" --specializers "$ckpt" --task "$task" --learner "$learner" --batches "${BATCHES:-10}" --seed 7 --out "${adapted}_adapted_${task}.json" ${ADAPT_ARGS:-}
    # shellcheck disable=SC2086
    "$M" eval --domain "$D" --strategy learned --specializers "${adapted}_adapted_${task}.json" --objects "$n" --task "$task" \
        --problems "${PROBLEMS:-50}" --seed "${PROBLEM_SEED:-7}" --max-effort "per-object:15" --timeout 10 --json "${prefix}_eval_${task}.json" --quiet ${EVAL_ARGS:-}
    python3 -c "import json,sys; d=json.load(open(sys.argv[1])); print(f\"{sys.argv[2]}: {d['solved']}/{d['problems']} solved\")" "${prefix}_eval_${task}.json" "$task"
done
