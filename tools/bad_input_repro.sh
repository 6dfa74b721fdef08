#!/usr/bin/env bash
# Re-runs every bad input of issue 19 ("Hardening") against the release
# binary and prints, for each, the command, its exit code, its wall time and
# the first lines of what it said. Nothing here may panic (exit 101), die of
# a signal (exit > 128) or hang (each command is cut at 120 s, exit 124).
#
#   cargo build --release --workspace && bash tools/bad_input_repro.sh
set -uo pipefail
cd "$(dirname "$0")/.."
M="${M:-$PWD/target/release/metatamp}"
T="$(mktemp -d)"
trap 'rm -rf "$T"' EXIT
cp domains/tabletop.rhai "$T/victim.rhai"

run() {
  local label="$1"; shift
  local start end code out
  start=$(date +%s.%N)
  out="$(timeout 120 "$@" 2>&1 </dev/null)"
  code=$?
  end=$(date +%s.%N)
  printf '\n### %s\n$ %s\nexit %s, %.1f s\n' "$label" "$(echo "$*" | sed "s|$T|T|g; s|$M|\$M|g")" "$code" "$(echo "$end - $start" | bc)"
  # The lines that say what happened: errors, stopped scripts, refused files.
  local said
  said="$(echo "$out" | grep -iE "error|stopped|truncat|refus|interrupted|warning" | head -3)"
  [ -n "$said" ] || said="$(echo "$out" | grep -v '^\s*$' | head -2)"
  echo "$said" | sed "s|$T|T|g" | cut -c1-400
}

echo "# issue 19: every bad input re-run ($(git rev-parse --short HEAD), $(date -u '+%Y-%m-%d %H:%M UTC'))"

# 1. large times
run "1 plan --timeout 1e300" "$M" plan --objects 1 --timeout 1e300
run "1 plan --timeout 1e19" "$M" plan --objects 1 --timeout 1e19
run "1 meta-train --eval-timeout 1e300" "$M" meta-train --objects 1 --iters 0 --eval-timeout 1e300 --out "$T/m1.json" --quiet
run "1 meta-train --plan-timeout 1e300" "$M" meta-train --objects 1 --iters 0 --plan-timeout 1e300 --out "$T/m2.json" --quiet
run "1 meta-train --ss-timeout 1e300" "$M" meta-train --objects 1 --iters 0 --learner ss --ss-timeout 1e300 --out "$T/m3.json" --quiet
"$M" meta-train --objects 1 --iters 0 --hidden 8 --out "$T/c.json" --quiet >/dev/null 2>&1
run "1 adapt --plan-timeout 1e300" "$M" adapt --specializers "$T/c.json" --task eval_cyl_mid --plan-timeout 1e300 --out "$T/a1.json"

# 2. truncated plugin
mkdir -p "$T/d"
head -c 200000 target/release/libmetatamp_rrt_connect.so > "$T/d/libmetatamp_rrt_connect.so"
run "2 a truncated plugin" "$M" --plugin-dir "$T/d" plugins --brief

# 3. nested / huge XML
python3 -c "print('<a>'*20000+'</a>'*20000)" > "$T/n.urdf"
run "3 XML nested 20000 deep" "$M" robot "$T/n.urdf"
python3 -c "print('<robot name=\"r\">' + '<link name=\"l\"/>'*100001 + '</robot>')" > "$T/big.urdf"
run "3 100001 elements" "$M" robot "$T/big.urdf"
python3 - "$T/chain.urdf" <<'EOF'
import sys
n = 200000
parts = ['<robot name="chain">'] + [f'<link name="l{i}"/>' for i in range(n)]
parts += [f'<joint name="j{i}" type="fixed"><parent link="l{i}"/><child link="l{i+1}"/></joint>' for i in range(n - 1)]
open(sys.argv[1], "w").write("".join(parts) + "</robot>")
EOF
run "3 a 200000-link chain" "$M" robot "$T/chain.urdf"

# 4. a runaway specializer under plan --timeout 5
sed 's/^fn grasp_front(s, args, step) {.*/fn grasp_front(s, args, step) { loop { let b = []; b.pad(99999, 1.0); } }/' domains/tabletop.rhai > "$T/loop.rhai"
run "4 a runaway specializer, plan --timeout 5" "$M" plan --domain "$T/loop.rhai" --objects 1 --timeout 5 --explain
sed 's/^fn frame_grasp(s, args, step) {/fn frame_grasp(s, args, step) { loop { let b = []; b.pad(99999, 1.0); }/' domains/tabletop.rhai > "$T/loopframe.rhai"
run "4 a runaway learned frame, meta-train --plan-timeout 0.5" "$M" meta-train --domain "$T/loopframe.rhai" --objects 1 --iters 2 --plan-timeout 0.5 --hidden 8 --out "$T/lf.json" --quiet
sed 's/^fn features(s, args, step) {/fn features(s, args, step) { loop { let b = []; b.pad(99999, 1.0); }/' domains/tabletop.rhai > "$T/loopfeat.rhai"
run "4 runaway features while sizing the networks (30 s setup limit)" "$M" meta-train --domain "$T/loopfeat.rhai" --objects 1 --iters 2 --hidden 8 --out "$T/lf2.json" --quiet

# 5. --resolution
run "5 --resolution 1e-12" "$M" plan --objects 1 --resolution 1e-12
run "5 --resolution 1e300" "$M" plan --objects 1 --resolution 1e300

# 6. --objects
run "6 --objects 2^64-1" "$M" eval --objects 18446744073709551615 --problems 3
run "6 --objects 0" "$M" plan --objects 0
run "6 --objects 30" "$M" eval --objects 30 --problems 2 --timeout 2

# 7. script errors hidden as 0 % / by plan
sed 's/^fn grasp_front(s, args, step) {.*/fn grasp_front(s, args, step) { [1.0, 2.0] }/' domains/tabletop.rhai > "$T/short.rhai"
run "7 eval, a specializer returning 2 numbers for 5" "$M" eval --domain "$T/short.rhai" --strategy handcrafted --objects 1 --problems 2 --timeout 5
run "7 plan, the same" "$M" plan --domain "$T/short.rhai" --objects 1 --timeout 5

# 8. overwriting inputs
run "8 plan --json names the domain" "$M" plan --domain "$T/victim.rhai" --objects 1 --json "$T/victim.rhai"
cmp -s domains/tabletop.rhai "$T/victim.rhai" && echo "(victim.rhai unchanged)"
run "8 eval --json names the checkpoint" "$M" eval --strategy learned --specializers "$T/c.json" --objects 1 --problems 1 --json "$T/c.json"
run "8 meta-train --out an existing checkpoint" "$M" meta-train --objects 1 --iters 0 --hidden 8 --out "$T/c.json" --quiet

# 9. outputs checked before the work
run "9 --json in a folder that does not exist" "$M" eval --objects 1 --problems 50 --json /nonexistent/dir/f.json

# 10. hangs
run "10 --threads 100000" "$M" eval --objects 1 --problems 2 --threads 100000
mkfifo "$T/fifo.rhai"
run "10 a FIFO as --domain" "$M" plan --domain "$T/fifo.rhai" --objects 1
timeout -s INT 3 "$M" eval --objects 1 --problems 20000 --timeout 0.001 --quiet --json "$T/partial.json" > "$T/partial.out" 2>&1
printf '\n### 10 eval --problems 20000 --timeout 0.001, Ctrl-C after 3 s\n'
grep interrupted "$T/partial.out" | sed "s|$T|T|g"
if [ -f "$T/partial.json" ]; then python3 -c "import json,sys; j=json.load(open(sys.argv[1])); print('partial results written:', j.get('problems'), 'problems,', j.get('solved'), 'solved, interrupted:', j.get('interrupted'))" "$T/partial.json"; else echo "no partial results"; fi

# 11. silent model errors in URDFs
python3 - "$T" <<'EOF'
import re, sys
t = sys.argv[1]
s = open("assets/iiwa14.urdf").read()
i = s.index("<joint"); j = s.index("<parent", i); k = s.index("/>", j) + 2
open(f"{t}/noparent.urdf", "w").write(s[:j] + s[k:])
m = re.search(r"<collision>.*?<geometry>(.*?)</geometry>", s, re.S)
open(f"{t}/nomesh.urdf", "w").write(s[:m.start(1)] + '<mesh filename="meshes/nowhere.stl"/>' + s[m.end(1):])
lim = re.search(r"<limit [^>]*/>", s)
open(f"{t}/nolimit.urdf", "w").write(s[:lim.start()] + s[lim.end():])
EOF
run "11 a joint without <parent>" "$M" robot "$T/noparent.urdf"
run "11 a missing mesh" "$M" robot "$T/nomesh.urdf"
run "11 a revolute joint without <limit>" "$M" robot "$T/nolimit.urdf"

# 12. a broken plugin in --plugin-dir
mkdir -p "$T/broken" && echo "not a library" > "$T/broken/libmetatamp_rrt_connect.so"
run "12 a broken plugin in a named folder" "$M" --plugin-dir "$T/broken" plan --objects 1

# 13. poisoned checkpoints
python3 - "$T" <<'EOF'
import json, sys
t = sys.argv[1]
v = json.load(open(f"{t}/c.json"))
e = json.loads(json.dumps(v)); e["networks"][1]["params"][3] += 1e-6
json.dump(e, open(f"{t}/edited.json", "w"))
p = json.loads(json.dumps(v)); p["networks"][1]["params"][3] = 1e300; p.pop("weights_checksum", None)
json.dump(p, open(f"{t}/poisoned.json", "w"))
EOF
run "13 a checkpoint with one weight edited" "$M" adapt --specializers "$T/edited.json" --task eval_cyl_mid --out "$T/a2.json"
run "13 a checkpoint with a 1e300 weight (no checksum)" "$M" adapt --specializers "$T/poisoned.json" --task eval_cyl_mid --out "$T/a3.json"

# 14. smaller
(cd "$T" && cp victim.rhai bare.rhai && run "14 a bare domain file name" "$M" plan --domain bare.rhai --objects 1 --timeout 5)
run "14 --tau 0" "$M" meta-train --objects 1 --iters 0 --tau 0 --out "$T/m4.json" --quiet
run "14 --t0 -5 (clap reads -5 as a flag)" "$M" meta-train --objects 1 --iters 0 --t0 -5 --out "$T/m5.json" --quiet
run "14 --t0=-5" "$M" meta-train --objects 1 --iters 0 --t0=-5 --out "$T/m5.json" --quiet
run "14 --n-grad-est 0" "$M" meta-train --objects 1 --iters 0 --n-grad-est 0 --out "$T/m6.json" --quiet
run "14 --specializers with the hand-crafted strategy" "$M" eval --strategy handcrafted --specializers "$T/c.json" --objects 1 --problems 1
run "14 --resume with another --hidden" "$M" meta-train --objects 1 --iters 1 --hidden 16 --resume "$T/c.json" --out "$T/c.json" --quiet
echo
echo "done"
