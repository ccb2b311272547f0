#!/bin/bash
# A Monte Carlo sharded over a Slurm job array: task K of N flies the runs i with i mod N = K
# of every scenario and mode (ccoguide reads K from SLURM_ARRAY_TASK_ID) into
# $OUT/shard-K-of-N on a folder every node sees. Merge the shards when the array is done
# (merge.sbatch, or `ccoguide montecarlo merge $OUT/shard-*-of-$SHARDS --out $OUT/merged`).
#
#   sbatch --array=0-7 --export=ALL,SHARDS=8,OUT=/shared/ccoguide/suite docs/cluster/montecarlo.sbatch
#   sbatch --dependency=afterok:<array job id> --export=ALL,SHARDS=8,OUT=/shared/ccoguide/suite docs/cluster/merge.sbatch
#
# Number the array tasks 0 … SHARDS − 1 (--array=0-7 for 8 shards). Every task must run the
# same ccoguide binary (put it on the shared folder): the merge refuses shards of another
# build. Nothing else is needed: no MPI, no database, only the binary and the shared folder.
#SBATCH --job-name=ccoguide-montecarlo
#SBATCH --cpus-per-task=2
#SBATCH --time=01:00:00
#SBATCH --output=ccoguide-%A_%a.out
set -euo pipefail

CCOGUIDE=${CCOGUIDE:-ccoguide}            # path of the binary (on the shared folder)
SHARDS=${SHARDS:?set SHARDS to the array size}
OUT=${OUT:?set OUT to a folder every task can write}
RUNS=${RUNS:-100}                         # runs per scenario and mode
SCENARIOS=${SCENARIOS:---suite}           # or e.g. "--scenarios paper-mc,my.json"
EXTRA=${EXTRA:-}                          # e.g. "--samples paper --params {\"horizon\":5}"

# shellcheck disable=SC2086 # SCENARIOS and EXTRA are lists of arguments
exec "$CCOGUIDE" montecarlo $SCENARIOS --runs "$RUNS" --shards "$SHARDS" \
    --threads "${SLURM_CPUS_PER_TASK:-0}" $EXTRA --out "$OUT"
