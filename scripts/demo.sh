#!/usr/bin/env bash
# The main job on built-in data: installs libtorch (idempotent), builds coseg, generates a
# synthetic repository and ingests it: ground truth (COSEG layout) for co-segmentation and
# evaluation, inconsistent components for prior training. Output in ./out/demo.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-libtorch.sh
cargo build --release --locked -p coseg-cli
coseg=./target/release/coseg
out=${1:-out/demo}
$coseg env
$coseg synth --out "$out/raw" --shapes 20 --seed 0
$coseg ingest --format coseg "$out/raw/coseg" --out "$out/dataset"
for category in chair table airplane lamp; do
  $coseg ingest --format components "$out/raw/components/$category" --out "$out/prior-data"
done
echo "demo: datasets in $out/dataset (ground truth) and $out/prior-data (components)"
