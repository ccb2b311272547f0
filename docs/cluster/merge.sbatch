#!/bin/bash
# Merges the shards of montecarlo.sbatch into what the unsharded run writes ($OUT/merged:
# table.json, table.md, runs.csv, figures). Refuses shards of different scenarios, seeds,
# modes, sample sets, parameters or builds, and a missing shard, naming what differs.
#SBATCH --job-name=ccoguide-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:10:00
#SBATCH --output=ccoguide-merge-%j.out
set -euo pipefail

CCOGUIDE=${CCOGUIDE:-ccoguide}
SHARDS=${SHARDS:?set SHARDS to the array size}
OUT=${OUT:?set OUT to the folder of the shards}

exec "$CCOGUIDE" montecarlo merge "$OUT"/shard-*-of-"$SHARDS" --out "$OUT/merged"
