#!/bin/bash
# A flight archive as a Slurm job array: 8 shards of one flight, one array task each.
#   sbatch deploy/slurm-array.sh /data/flight /data/out
# Each task fuses its contiguous 1/8 of the pairs (`--shard auto/8` reads SLURM_ARRAY_TASK_ID,
# minus SLURM_ARRAY_TASK_MIN) into its own run database. When all are done:
#   irfuse db merge /data/out/run.sqlite /data/out/shard-*.sqlite
# (or submit the merge with --dependency=afterany:<array job id>). A requeued task resumes.
#SBATCH --job-name=irfuse-flight
#SBATCH --array=0-7
#SBATCH --cpus-per-task=4
#SBATCH --mem=8G
#SBATCH --time=02:00:00
#SBATCH --requeue
set -u
flight=${1:?flight folder}
out=${2:?output folder}
irfuse batch \
  --thermal "$flight/thermal" --rgb "$flight/rgb" \
  --thermal-times "$flight/thermal.csv" --rgb-times "$flight/rgb.csv" \
  --out "$out" --db "$out/shard-${SLURM_ARRAY_TASK_ID}.sqlite" \
  --shard auto/8 --no-html --jobs "${SLURM_CPUS_PER_TASK:-4}"
rc=$?
# 1: some pairs failed and are recorded in the database; anything else is a real error.
[ "$rc" -le 1 ] && exit 0 || exit "$rc"
