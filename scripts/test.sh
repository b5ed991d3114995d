#!/usr/bin/env bash
# The whole test suite, from a fresh clone: installs libtorch and the test tools (both
# idempotent), then runs every test of the workspace, doctests included.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-libtorch.sh
scripts/install-test-tools.sh
export COSEG_S3S_FS="${COSEG_CACHE:-$HOME/.cache/coseg}/tools/bin/s3s-fs"
# Binaries find libtorch through their rpath; doctests run from a temporary folder that
# the rpath cannot reach, so they get the library path.
export LD_LIBRARY_PATH="$PWD/.libtorch/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
# A fresh clone gains nothing from incremental state, which is several GB on disk.
if [ -n "${CI:-}" ]; then export CARGO_INCREMENTAL=0; fi
log=$(mktemp)
trap 'rm -f "$log"' EXIT
status=0
cargo test --workspace --locked "$@" 2>&1 | tee "$log" || status=$?
# What the workspace lints promise, checked: formatting, clippy and the docs, warnings denied.
lints=0
cargo fmt --all --check || lints=$?
cargo clippy --workspace --all-targets --locked -- -D warnings || lints=$?
RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps --locked || lints=$?
if [ "$lints" -ne 0 ]; then
  echo "coseg: formatting, clippy or the docs have warnings (see above)" >&2
  if [ "$status" -eq 0 ]; then status=$lints; fi
fi
# One closing line for the whole suite (cargo prints one per test binary).
awk '/^test result:/ { for (i = 1; i <= NF; i++) { if ($(i+1) ~ /^passed/) p += $i; if ($(i+1) ~ /^failed/) f += $i } }
     END { printf "coseg: %d passed, %d failed\n", p, f }' "$log"
exit "$status"
