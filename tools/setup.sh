#!/usr/bin/env bash
# One-time set-up of a fresh Debian machine for metatamp: system packages the
# optional plugins and the tests need. Safe to re-run. Needs root (or sudo).
set -euo pipefail
SUDO=""
if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi

need_apt=()
# OMPL for plugins/ompl (the plugin builds without it, as a fallback that says so).
pkg-config --exists ompl 2>/dev/null || need_apt+=(libompl-dev)
command -v pkg-config >/dev/null || need_apt+=(pkg-config)
command -v g++ >/dev/null || need_apt+=(g++)

if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing ${need_apt[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}" >/dev/null
fi
echo "setup: done (OMPL $(pkg-config --modversion ompl 2>/dev/null || echo 'not found'))"
# The plan viewer's browser test (core/tests/view_browser.rs) renders
# pages with headless Debian chromium (software WebGL); DejaVu for its text.
need_view=()
command -v chromium >/dev/null || need_view+=(chromium)
[ -f /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf ] || need_view+=(fonts-dejavu-core)
if [ ${#need_view[@]} -gt 0 ]; then
  echo "setup: installing ${need_view[*]}"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_view[@]}" >/dev/null
fi
echo "setup: browser $(command -v chromium >/dev/null && chromium --version 2>/dev/null | head -1 || echo 'not found')"
# Record what is installed: a recorded package is required from then on (its
# build script and tests fail instead of falling back or skipping; see
# plugins/api/src/setup.rs), so the README's test command runs the OMPL and
# browser tests here.
root="$(cd "$(dirname "$0")/.." && pwd)"
mkdir -p "$root/.metatamp"
{
  echo "# written by tools/setup.sh on $(date -u +%Y-%m-%d): packages the tests require here"
  if pkg-config --exists ompl 2>/dev/null; then echo "ompl=$(pkg-config --modversion ompl)"; fi
  if command -v chromium >/dev/null; then echo "browser=$(command -v chromium)"; fi
} > "$root/.metatamp/setup.env.tmp"
mv "$root/.metatamp/setup.env.tmp" "$root/.metatamp/setup.env"
echo "setup: recorded $(grep -v '^#' "$root/.metatamp/setup.env" | tr '\n' ' ')in .metatamp/setup.env"
