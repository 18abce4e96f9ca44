#!/bin/sh
# The merge after docs/jobs/relight-bake.sbatch (submitted with --dependency=afterok on it).
#SBATCH --job-name=relight-merge
#SBATCH --cpus-per-task=1
#SBATCH --mem=4G
#SBATCH --time=00:30:00
#SBATCH --output=relight-merge.log
relight bake merge parts/part-*-of-4.bundle -o scene.bundle
