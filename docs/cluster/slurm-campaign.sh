#!/usr/bin/env bash
# A ctwin campaign as a Slurm job array: each array task runs one shard, on all the cores it
# was given. Submit the array, then the merge once every task has ended:
#
#   jobid=$(sbatch --parsable --array=0-15 docs/cluster/slurm-campaign.sh)
#   sbatch --dependency=afterok:$jobid docs/cluster/slurm-merge.sh
#
# Settings come from the environment (sbatch passes it on): SCENARIO, RUNS, OUT (a folder on
# the shared file system), and CTWIN (the ctwin binary; `ctwin` on PATH by default). The
# array's size is the shard count: a campaign cut into any number of shards merges into the
# same campaign.json.
#SBATCH --job-name=ctwin-campaign
#SBATCH --cpus-per-task=8
#SBATCH --time=04:00:00
#SBATCH --output=ctwin-campaign-%A_%a.log
set -euo pipefail
: "${SCENARIO:?set SCENARIO to the scenario file}"
: "${RUNS:?set RUNS to the number of runs of the campaign}"
: "${OUT:?set OUT to the campaign folder on the shared file system}"
CTWIN=${CTWIN:-ctwin}
shard=${SLURM_ARRAY_TASK_ID:?run this as a job array (sbatch --array=0-K)}
shards=${SLURM_ARRAY_TASK_COUNT:?run this as a job array (sbatch --array=0-K)}
"$CTWIN" campaign --scenario "$SCENARIO" --runs "$RUNS" \
  --jobs "${SLURM_CPUS_PER_TASK:-1}" --shard "$shard/$shards" \
  --out "$OUT/shard-$shard" ${FAST:+--fast}
