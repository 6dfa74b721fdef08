#!/usr/bin/env bash
# Installs libtorch for the tch specializer backend (plugins/specializer-tch)
# and builds that plugin where metatamp's plugin search finds it.
#
# Why PyPI wheels: the only registries reachable from our machines are
# crates.io, PyPI and Debian's; the PyTorch wheel carries a complete libtorch
# (headers, CMake files, shared libraries). No CPU-only torch is on PyPI, but
# for CPU use the CUDA build needs only two of its CUDA runtime wheels to
# load, so we install exactly those with --no-deps (~550 MB instead of
# several GB). `tch` 0.27 requires libtorch 2.15.0 exactly.
#
# Usage:
#   bash tools/setup-libtorch.sh            # install (if missing) and build the plugin
#   bash tools/setup-libtorch.sh --no-build # install only
#   bash tools/setup-libtorch.sh --print    # print the LIBTORCH path only (installs if missing)
#
# Idempotent: an existing install in $METATAMP_LIBTORCH_DIR (default
# ~/.cache/metatamp/libtorch) with the right version is reused.
# Prints `LIBTORCH=<path>` so that callers can `eval` the last line.
set -euo pipefail
cd "$(dirname "$0")/.."

TORCH_VERSION=2.15.0
CUDA_RUNTIME_VERSION=13.2.86
CUPTI_VERSION=13.2.86
DIR="${METATAMP_LIBTORCH_DIR:-${HOME:-/root}/.cache/metatamp/libtorch}"
PYTHON="${PYTHON:-python3}"

build=1
print_only=0
for arg in "$@"; do
  case "$arg" in
    --no-build) build=0 ;;
    --print) build=0; print_only=1 ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "setup-libtorch: unknown argument '$arg' (try --help)" >&2; exit 2 ;;
  esac
done

log() { if [ "$print_only" = 0 ]; then echo "setup-libtorch: $*" >&2; fi; }

LIBTORCH="$DIR/torch"
stamp="$DIR/.metatamp-installed"
want="torch==$TORCH_VERSION nvidia-cuda-runtime==$CUDA_RUNTIME_VERSION nvidia-cuda-cupti==$CUPTI_VERSION"

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -f "$LIBTORCH/lib/libtorch_cpu.so" ]; then
  log "libtorch $TORCH_VERSION already installed in $DIR"
else
  if ! "$PYTHON" -m pip --version >/dev/null 2>&1; then
    echo "setup-libtorch: needs $PYTHON with pip to fetch the torch wheel from PyPI (apt-get install python3-pip, or set PYTHON)" >&2
    exit 1
  fi
  log "installing $want into $DIR (about 550 MB; a few minutes)"
  mkdir -p "$DIR"
  # --target keeps it out of the system's site-packages; --no-deps avoids the
  # rest of the CUDA stack, which CPU use does not need.
  # shellcheck disable=SC2086
  "$PYTHON" -m pip install --quiet --disable-pip-version-check --root-user-action=ignore --no-deps --upgrade \
    --target "$DIR" $want >&2
  if [ ! -f "$LIBTORCH/lib/libtorch_cpu.so" ]; then
    echo "setup-libtorch: pip finished but $LIBTORCH/lib/libtorch_cpu.so is missing" >&2
    exit 1
  fi
  echo "$want" >"$stamp"
  log "installed libtorch $TORCH_VERSION in $LIBTORCH"
fi

if [ "$build" = 1 ]; then
  # torch-sys compiles a C++ shim (tools/setup.sh installs g++ too, but this
  # script may run first).
  if ! command -v g++ >/dev/null 2>&1; then
    SUDO=""
    if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
    log "installing g++ (torch-sys compiles C++)"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq g++ >/dev/null
  fi
  # Its own workspace and target dir (torch-sys cannot build without
  # libtorch, so the root workspace leaves this crate out); release, since
  # the C++ shim of torch-sys is compiled once per profile (~5 min).
  log "building the tch plugin (plugins/specializer-tch)"
  LIBTORCH="$LIBTORCH" CARGO_TARGET_DIR="$PWD/target/tch" \
    cargo build --release --locked --manifest-path plugins/specializer-tch/Cargo.toml >&2
  lib=target/tch/release/libmetatamp_specializer_tch.so
  # Next to the CLI and the test binaries, where the plugin search looks.
  # Copy then rename: a running process that has the old file mapped keeps it.
  for profile in debug release; do
    mkdir -p "target/$profile"
    cp "$lib" "target/$profile/.libmetatamp_specializer_tch.so.tmp"
    mv -f "target/$profile/.libmetatamp_specializer_tch.so.tmp" "target/$profile/libmetatamp_specializer_tch.so"
  done
  log "installed the tch plugin as target/debug/ and target/release/libmetatamp_specializer_tch.so"
  log "(or point --plugin-dir / METATAMP_PLUGIN_PATH at $PWD/target/tch/release)"
fi
echo "LIBTORCH=$LIBTORCH"
