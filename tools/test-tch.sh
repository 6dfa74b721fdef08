#!/usr/bin/env bash
# Installs libtorch and builds the tch plugin if needed (tools/setup-libtorch.sh),
# then runs the tests that compare it with the native backend, REQUIRING the
# plugin (no skipping).
#
# Usage:
#   bash tools/test-tch.sh           # tests/tch_backend.rs + the crate's own tests
#   bash tools/test-tch.sh --bench   # also the native-vs-tch benchmark (release)
set -euo pipefail
cd "$(dirname "$0")/.."

bench=0
for arg in "$@"; do
  case "$arg" in
    --bench) bench=1 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "test-tch: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

eval "$(bash tools/setup-libtorch.sh | tail -n 1)"
export LIBTORCH
export METATAMP_REQUIRE_TCH=1
cargo test -p metatamp-core --test tch_backend -- --nocapture
# The crate's own tests (export, clone) in its workspace; release reuses the
# build that setup-libtorch.sh made.
CARGO_TARGET_DIR="$PWD/target/tch" \
  cargo test --release --locked --manifest-path plugins/specializer-tch/Cargo.toml
if [ "$bench" = 1 ]; then
  CARGO_TARGET_DIR="$PWD/target/tch" \
    cargo bench --locked --manifest-path plugins/specializer-tch/Cargo.toml --bench backends
fi
