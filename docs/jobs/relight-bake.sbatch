#!/bin/sh
# A sharded bake on Slurm (docs/scale.md): a job array of 4 tasks, each baking shard
# $SLURM_ARRAY_TASK_ID/4 of pipeline.toml (in the directory sbatch runs from, on a shared file
# system) into parts/; then the merge, once every task has succeeded:
#
#   jobid=$(sbatch --parsable docs/jobs/relight-bake.sbatch)
#   sbatch --dependency=afterok:$jobid docs/jobs/relight-merge.sbatch
#
# Keep --array=0-(N-1) and the /4 of --shard equal.
#SBATCH --job-name=relight-bake
#SBATCH --array=0-3
#SBATCH --cpus-per-task=2
#SBATCH --mem=2G
#SBATCH --time=02:00:00
#SBATCH --output=relight-bake-%a.log
mkdir -p parts &&
relight bake pipeline.toml --shard "$SLURM_ARRAY_TASK_ID/4" \
  -o "parts/part-$SLURM_ARRAY_TASK_ID-of-4.bundle"
