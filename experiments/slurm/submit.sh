#!/bin/bash
# Submit a sharded sweep as a Slurm job array and a merge job that runs when every shard
# succeeded.
#
#   experiments/slurm/submit.sh FAMILY.toml N OUTDIR [sweep flags...]
#
# Prints the two job ids (array, merge). Run from the repository root (paths are relative to it).
set -euo pipefail
if [ $# -lt 3 ]; then
    echo "usage: $0 FAMILY.toml N OUTDIR [sweep flags...]" >&2
    exit 2
fi
FAMILY=$1 N=$2 OUTDIR=$3
shift 3
here=$(dirname "$0")
export FAMILY N OUTDIR SWEEP_FLAGS="$*" CUSPIDAL=${CUSPIDAL:-$PWD/target/release/cuspidal}
mkdir -p "$OUTDIR"
array=$(sbatch --parsable --array=0-$((N - 1)) --chdir="$PWD" --output="$OUTDIR/sweep-%A_%a.out" \
    --export=ALL "$here/sweep_array.sbatch")
array=${array%%;*}
merge=$(sbatch --parsable --dependency=afterok:"$array" --chdir="$PWD" --output="$OUTDIR/merge-%j.out" \
    --export=ALL "$here/merge.sbatch")
merge=${merge%%;*}
echo "$array $merge"
