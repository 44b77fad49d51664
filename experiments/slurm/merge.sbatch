#!/bin/bash
# Merge the shard CSVs of a sweep (run after the array: --dependency=afterok:<array job id>).
# `cuspidal merge` fails (and this job with it) when a member is missing or appears twice.
#
# Environment: N, OUTDIR, CUSPIDAL as in sweep_array.sbatch; MERGED (default $OUTDIR/merged.csv).
#SBATCH --job-name=cusp-merge
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%j.out
set -euo pipefail
: "${N:?set N}" "${OUTDIR:?set OUTDIR}"
CUSPIDAL=${CUSPIDAL:-target/release/cuspidal}
MERGED=${MERGED:-$OUTDIR/merged.csv}
shards=()
for ((i = 0; i < N; i++)); do shards+=("$OUTDIR/shard_$i.csv"); done
"$CUSPIDAL" merge "${shards[@]}" --out "$MERGED"
