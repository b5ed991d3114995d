#!/usr/bin/env bash
# The main job on built-in data: installs libtorch (idempotent), builds coseg, and runs
# pipelines/demo.toml: synthetic chairs and tables → a prior per category trained on their
# inconsistent components → co-segmentation in overlapping batches → stitching → evaluation
# against the synthetic ground truth → the labels written back onto the synthetic meshes
# (out/demo/labels) → an HTML report to look at (out/demo/report/index.html). Output in
# ./out/demo (or the folder given); a rerun reuses every finished stage.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install-libtorch.sh
cargo build --release --locked -p coseg-cli
coseg=./target/release/coseg
$coseg env
# One worker per core: the categories' priors and the batches run side by side.
workers=$(nproc 2>/dev/null || echo 1)
out="${1:-out/demo}"
$coseg run pipelines/demo.toml --threads "$workers" --out "$out"
$coseg export "$out" --out "$out/labels"
$coseg report "$out" --out "$out/report"
