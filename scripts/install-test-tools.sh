#!/usr/bin/env bash
# Installs what the test suite needs beyond cargo, idempotently, caching in
# ${COSEG_CACHE:-~/.cache/coseg} so fresh clones on one machine reuse it:
#   - s3s-fs 0.14.1, a local S3 server for the object-store tests (0.17 needs a newer Rust);
#   - pyarrow, to check that our Parquet output reads as is in Python;
#   - Debian's chromium, to open `coseg report`'s HTML headless and check every image loads.
set -euo pipefail
cache="${COSEG_CACHE:-$HOME/.cache/coseg}"
tools="$cache/tools"
if [ ! -x "$tools/bin/s3s-fs" ]; then
  echo "install-test-tools: building s3s-fs 0.14.1 (a few minutes, once)" >&2
  cargo install --quiet s3s-fs@0.14.1 --features binary --locked --root "$tools"
fi
if ! python3 -c "import pyarrow" 2>/dev/null; then
  echo "install-test-tools: installing pyarrow" >&2
  python3 -m pip install --quiet --disable-pip-version-check pyarrow==26.0.1
fi
if [ ! -x /usr/bin/chromium ]; then
  echo "install-test-tools: installing chromium (Debian package)" >&2
  sudo=""
  if [ "$(id -u)" -ne 0 ]; then sudo="sudo"; fi
  $sudo apt-get install -y -qq chromium >/dev/null || {
    $sudo apt-get update -qq && $sudo apt-get install -y -qq chromium >/dev/null
  }
fi
