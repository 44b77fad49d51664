#!/bin/bash
# One shard of a cuspidality sweep per array task.
#
#   sbatch --array=0-$((N-1)) --export=ALL,FAMILY=...,N=...,OUTDIR=... sweep_array.sbatch
#
# Environment:
#   FAMILY       family file (TOML), e.g. experiments/orth3r_family.toml
#   N            number of shards (= array size); task i runs `--shard i/N`
#   OUTDIR       directory for the shard CSVs (shared between the nodes)
#   CUSPIDAL     the cuspidal binary (default: target/release/cuspidal)
#   SWEEP_FLAGS  extra sweep flags, e.g. "--domain torus --eps 1e-4"
# A task that is requeued or resubmitted resumes its shard (`--resume`): finished robots are
# not computed twice.
#SBATCH --job-name=cusp-sweep
#SBATCH --cpus-per-task=1
#SBATCH --output=%x-%A_%a.out
set -euo pipefail
: "${FAMILY:?set FAMILY}" "${N:?set N}" "${OUTDIR:?set OUTDIR}"
CUSPIDAL=${CUSPIDAL:-target/release/cuspidal}
mkdir -p "$OUTDIR"
export RAYON_NUM_THREADS=${SLURM_CPUS_PER_TASK:-1}
# shellcheck disable=SC2086
"$CUSPIDAL" sweep "$FAMILY" --shard "$SLURM_ARRAY_TASK_ID/$N" \
    --out "$OUTDIR/shard_${SLURM_ARRAY_TASK_ID}.csv" --resume ${SWEEP_FLAGS:-}
