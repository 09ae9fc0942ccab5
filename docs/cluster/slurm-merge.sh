#!/usr/bin/env bash
# Merge a ctwin campaign's shards (after slurm-campaign.sh's array): OUT/campaign.json and
# OUT/runs/. Exits 1 when a shard's runs are missing (the merged file says which).
#SBATCH --job-name=ctwin-campaign-merge
#SBATCH --cpus-per-task=1
#SBATCH --time=00:10:00
set -euo pipefail
: "${OUT:?set OUT to the campaign folder on the shared file system}"
CTWIN=${CTWIN:-ctwin}
"$CTWIN" campaign merge --out "$OUT/merged" "$OUT"/shard-*
