#!/usr/bin/env bash
# One coseg job as a Slurm array: every array task is one timely process.
#
#   sbatch --array=0-3 configs/cluster/slurm-array.sh pipelines/demo.toml /shared/out/demo
#
# Process index = SLURM_ARRAY_TASK_ID, processes = SLURM_ARRAY_TASK_COUNT. The tasks do not
# know each other's nodes in advance, so they meet on the shared output folder: each writes
# its own `host:port` to hosts/<index>, waits until all have, and joins them in index order
# into the hostfile (the same file in every task). All tasks must see one output location
# (a shared file system or an s3:// URL with a shared staging folder for the hostfile).
#SBATCH --job-name=coseg
#SBATCH --cpus-per-task=2
#SBATCH --time=04:00:00
set -euo pipefail
job=${1:?job file}
out=${2:?shared output folder}
index=${SLURM_ARRAY_TASK_ID:?run under sbatch --array}
count=${SLURM_ARRAY_TASK_COUNT:?run under sbatch --array}
port=$((4100 + index))           # distinct per task, so tasks may share a node
meet="$out/.rendezvous/${SLURM_ARRAY_JOB_ID:-job}"
mkdir -p "$meet"
echo "$(hostname -f):$port" > "$meet/$index.tmp" && mv "$meet/$index.tmp" "$meet/$index"
while [ "$(ls "$meet" | grep -c '^[0-9]*$')" -lt "$count" ]; do sleep 2; done
for i in $(seq 0 $((count - 1))); do cat "$meet/$i"; done > "$meet/hostfile.$index"
# Workers per process from the cores Slurm gave the task; coseg splits libtorch threads
# among the workers of all processes on one host.
exec coseg run "$job" --out "$out" \
  --threads "${SLURM_CPUS_PER_TASK:-1}" \
  --processes "$count" --process "$index" --hostfile "$meet/hostfile.$index" \
  --connect-timeout 600
