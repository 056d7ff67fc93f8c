#!/usr/bin/env bash
# One shard of a formation sweep per Slurm array task; all tasks write into one DIR.
#
#   sbatch --array=0-<N-1> sweeps/cluster/slurm-array.sh SWEEP.toml DIR [formation sweep flags...]
#
# e.g. sbatch --array=0-31 -c 8 sweeps/cluster/slurm-array.sh sweeps/table7_1_camera.toml /scratch/t71
#
# - The binary is $FORMATION, else `formation` on PATH.
# - Each task runs `formation sweep SWEEP --out DIR --shard auto --resume`: the shard comes from
#   SLURM_ARRAY_TASK_ID/_MIN/_COUNT, the parallelism from SLURM_CPUS_PER_TASK (`-c`), and a
#   requeued or re-submitted task continues where it stopped. A second task handed the same
#   shard while the first still runs (a misconfigured array, a requeue racing its original) is
#   refused with exit 2 by the shard's lock in DIR, naming the holder; the lock dies with its
#   holder, so a requeue after a kill starts at once.
# - The first task submits the finalize step once, as a job depending on the whole array with
#   `afterany` (so it runs even when some runs or tasks failed): it checks that every planned run
#   has a row, merges the shard manifests into DIR/manifest.json and writes DIR/_SUCCESS.
# - Extra arguments (e.g. --set sim.duration_s=60) go to both the shards and the finalize step,
#   which must see the same plan.
#SBATCH --job-name=formation-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=formation-sweep-%A_%a.out
set -euo pipefail

if [ $# -lt 2 ]; then
    echo "usage: sbatch --array=0-<N-1> $0 SWEEP.toml DIR [formation sweep flags...]" >&2
    exit 2
fi
SWEEP=$1
DIR=$2
shift 2

FORMATION=${FORMATION:-$(command -v formation || true)}
if [ -z "$FORMATION" ] || [ ! -x "$FORMATION" ]; then
    echo "error: no formation binary: set FORMATION=/path/to/formation or put it on PATH" >&2
    exit 2
fi
if [ -z "${SLURM_ARRAY_TASK_ID:-}" ]; then
    echo "error: not an array task; submit with: sbatch --array=0-<N-1> $0 $SWEEP $DIR" >&2
    exit 2
fi

if [ "$SLURM_ARRAY_TASK_ID" = "${SLURM_ARRAY_TASK_MIN:-0}" ]; then
    # Once per array job, even if this task is requeued: the marker is created exclusively.
    mkdir -p "$DIR"
    marker="$DIR/.finalize-submitted-$SLURM_ARRAY_JOB_ID"
    if (set -o noclobber; echo "$SLURM_JOB_ID" >"$marker") 2>/dev/null; then
        finalize=$(printf '%q ' "$FORMATION" sweep "$SWEEP" --out "$DIR" --finalize "$@")
        sbatch --parsable --job-name=formation-finalize \
            --dependency="afterany:$SLURM_ARRAY_JOB_ID" \
            --cpus-per-task=1 --output="formation-finalize-%j.out" \
            --wrap "$finalize"
    fi
fi

exec "$FORMATION" sweep "$SWEEP" --out "$DIR" --shard auto --resume "$@"
