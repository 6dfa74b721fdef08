#!/usr/bin/env bash
# Regenerates the viewer screenshots under docs/img/ (issue 20): headless
# chromium on the plan page of the 5-object hand-crafted plan (eval_mix_all,
# seed 2: `metatamp plan --objects 5 --seed 2 --strategy handcrafted --view
# FILE.html` solves the same problem), taken by the browser test itself
# (core/tests/view_browser.rs, METATAMP_KEEP_SCREENSHOTS), so the
# pictures are of the page the test checks.
#   docs/img/viewer_5obj_midway.png      the plan mid-way: labels, goal region, ghost, trail
#   docs/img/viewer_failure_<kind>.png   one failed attempt of each kind the search recorded
#   docs/img/viewer_failures.png         the first of those (with the timeline of all kinds)
#   docs/img/viewer_nowebgl.png          chromium --disable-3d-apis: the text fallback
# Needs chromium (bash tools/setup.sh). Usage: bash tools/viewer_screenshots.sh
set -euo pipefail
cd "$(dirname "$0")/.."
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
METATAMP_REQUIRE_BROWSER=1 METATAMP_KEEP_SCREENSHOTS="$out" \
  nice -n 10 cargo test --release -p metatamp-core --test view_browser -- --nocapture
mkdir -p docs/img
rm -f docs/img/viewer_failure_*.png
cp "$out"/viewer_*.png docs/img/
for k in collision ik motion effect apply script; do
  if [ -f "$out/viewer_failure_$k.png" ]; then cp "$out/viewer_failure_$k.png" docs/img/viewer_failures.png; break; fi
done
echo "page: $(stat -c %s "$out/viewer_5obj.html") bytes"
ls -l docs/img/viewer_*.png
