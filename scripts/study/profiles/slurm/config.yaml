# The study on a Slurm cluster:
#   pip install snakemake-executor-plugin-slurm       (on the submit host, next to snakemake)
#   snakemake -s scripts/study/Snakefile --profile scripts/study/profiles/slurm
# Every rule declares threads, mem_mb and runtime (minutes, estimated from the case's
# drones x tasks x horizon in study_config.py, doubled on a retry); the plugin submits
# each job with sbatch --cpus-per-task={threads} --mem={mem_mb}M --time={runtime}.
# Needs a filesystem shared by the submit host and the nodes (the case folders), and the
# stlmission CLI on the nodes' PATH (or `stlmission: /path/to/venv/bin/stlmission` in
# the study config). profiles/default (keep-going, rerun-incomplete) applies as well.
executor: slurm
jobs: 200                 # jobs queued or running at once
latency-wait: 60          # seconds to wait for a finished job's files on the shared filesystem
retries: 1                # a job that ran out of time or memory is resubmitted once, with 2x
max-status-checks-per-second: 1
default-resources:
  mem_mb: 1000            # for a rule without its own estimate
  runtime: 10
  # slurm_account: my_account        # site specific: uncomment and set
  # slurm_partition: short
# set-resources:          # per-rule overrides, e.g. long flights on another partition
  # simulate:
  #   slurm_partition: long
